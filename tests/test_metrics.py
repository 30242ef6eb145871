"""Tests of dualmp.metrics: strict verification, correctness, difficulty, SPARC and quality."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings, strategies as st

from dualmp.dynamics import Drift
from dualmp.geometry import min_signed_distance
from dualmp.metrics import (
    ETA_MIN, ROLLOUT_COLUMNS, SPARC_MINJERK, correctness, difficulty, evaluate_rollout,
    minimum_jerk_speed, quality, sparc, verify,
)
from dualmp.planners.base import Rollout
from dualmp.routing import reference_route
from dualmp.scenario import Scenario

BOX = [1.5, 1.5, 3.5, 3.5]  # on the start–goal diagonal: the straight line is blocked
R = 0.25


def make(obstacles=(), **kw) -> Scenario:
    args = dict(bounds=(-10, 10, -10, 10), start=(5, 5), goal=(0, 0), goal_tol=0.5,
                drift=Drift("sink", a=0.5, b=0.5, shear=0.1)) | kw
    return Scenario(obstacles=np.array(obstacles, dtype=float).reshape(-1, 4), **args)


ONE_BOX = make([BOX])  # shared so its reference route is computed once


def polyline(points, per_segment: int = 1) -> np.ndarray:
    """States along a polyline, each segment split into `per_segment` steps."""
    p = np.asarray(points, dtype=float)
    t = np.linspace(0.0, 1.0, per_segment + 1)[:-1]
    out = [a + t[:, None] * (b - a) for a, b in zip(p[:-1], p[1:])]
    return np.vstack(out + [p[-1:]])


def minjerk_line(sc: Scenario, duration: float, end=None) -> np.ndarray:
    """A straight rest-to-rest minimum-jerk movement from start to `end`, sampled at sc.dt."""
    end = sc.goal if end is None else np.asarray(end, float)
    n = int(round(duration / sc.dt))
    tau = np.linspace(0.0, 1.0, n + 1)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    return sc.start + s[:, None] * (end - sc.start)


# ---------------------------------------------------------------- verify
def test_segment_grazing_a_corner_between_clear_samples_fails():
    # The top-left corner (2.57, 2.43) lies 0.099 from the diagonal between the
    # samples (3, 3) and (2, 2); every sample is ≥ 0.57 from the box.
    sc = make([[2.57, 1.0, 4.0, 2.43]])
    states = polyline([sc.start, sc.goal], per_segment=5)
    assert (min_signed_distance(states, sc.obstacles) >= 0.5).all()
    v = verify(sc, states)
    assert v.reached_goal and v.in_workspace and v.within_horizon
    assert not v.success and not v.collision_free and not v.obstacle_free
    assert v.n_collisions == 1 and v.first_collision == 2
    assert v.min_clearance == pytest.approx(0.07 * math.sqrt(2) - R, abs=1e-9)
    assert correctness(sc, states) < 1.0


def test_exact_touch_is_allowed_and_closer_is_not():
    sc = make([[-3.0, -4.0, 3.0, 0.5]], start=(-5, 0.75), goal=(5, 0.75))
    ok = polyline([sc.start, sc.goal], per_segment=20)  # 0.75 - 0.5 = r exactly
    v = verify(sc, ok)
    assert v.success and v.min_clearance == 0.0
    bad = ok - np.array([0.0, 1e-9])
    assert not verify(sc, bad).success


def test_successful_trajectory_fields():
    sc = make()
    states = polyline([sc.start, (5, 0), (0, 0)], per_segment=10)
    v = verify(sc, states)
    assert v.success and v.collision_free and v.steps == 20
    assert v.path_length == pytest.approx(10.0) and v.l1_length == pytest.approx(10.0)
    assert v.final_goal_error == pytest.approx(0.0, abs=1e-12)
    assert v.min_clearance == math.inf and v.n_collisions == 0 and v.first_collision == -1


@pytest.mark.parametrize("case, field", [
    ("outside", "in_workspace"), ("horizon", "within_horizon"), ("short", "reached_goal"),
    ("nan", "finite"), ("wrong_start", "starts_at_start"),
])
def test_each_condition_is_required(case, field):
    sc = make(horizon=900)
    states = polyline([sc.start, sc.goal], per_segment=10)
    if case == "outside":
        states = polyline([sc.start, (5, 10.5), (0, 0)], per_segment=10)
    elif case == "horizon":
        sc = make(horizon=9)
    elif case == "short":
        states = states[:-1]  # ends 0.71 from the goal
    elif case == "nan":
        states[4] = np.nan
    elif case == "wrong_start":
        states = states + 1e-3
    v = verify(sc, states)
    assert not getattr(v, field) and not v.success
    others = {"in_workspace", "within_horizon", "reached_goal", "finite", "starts_at_start"} - {field}
    if case != "nan":  # a non-finite state also leaves the workspace and ends the trajectory
        assert all(getattr(v, f) for f in others)
    c = correctness(sc, states, verification=v)
    assert 0.0 < c < 1.0


def test_outside_states_count_as_collisions():
    sc = make()
    states = polyline([sc.start, (5, 12), (0, 0)], per_segment=10)
    v = verify(sc, states)
    n_out = int((states[:, 1] > 10).sum())
    assert n_out > 0 and v.n_collisions == n_out and not v.collision_free and v.obstacle_free


def test_single_state_is_valid_input():
    sc = make()
    v = verify(sc, sc.start[None])
    assert v.steps == 0 and not v.reached_goal and not v.success and v.path_length == 0.0
    at_goal = make(start=(0.2, 0.1))
    v = verify(at_goal, at_goal.start[None])
    assert v.success and v.steps == 0
    assert correctness(at_goal, at_goal.start[None]) == 1.0
    qs = quality(at_goal, at_goal.start[None])
    assert all(ETA_MIN <= x <= 1.0 for x in (qs.q, qs.eta_path, qs.eta_smooth, qs.eta_clear))
    with pytest.raises(ValueError):
        verify(sc, np.zeros((0, 2)))


# ---------------------------------------------------------------- correctness
def test_correctness_hand_computation():
    sc = make([[2.57, 1.0, 4.0, 2.43]])
    states = np.array([[5.0, 5.0], [3.0, 3.0], [2.0, 2.0], [2.0, 1.0]])  # grazes, ends 1*sqrt(5) off
    l1 = 4.0 + 2.0 + 1.0
    e = math.sqrt(5.0)
    v = verify(sc, states)
    assert v.n_collisions == 1  # (2,2)-(2,1) stays 0.57 from the box
    assert correctness(sc, states) == pytest.approx(1.0 / (1.0 + l1 + e + 5.0 * 1))
    assert correctness(sc, states, lambda_col=0.0) == pytest.approx(1.0 / (1.0 + l1 + e))


def test_collision_count_is_bounded_at_ten():
    sc = make([[-1.0, 2.0, 6.0, 3.0]])
    states = polyline([sc.start, (5, -1), sc.goal], per_segment=100)
    v = verify(sc, states)
    assert v.n_collisions > 10
    assert correctness(sc, states) == pytest.approx(1.0 / (1.0 + v.l1_length + v.final_goal_error + 50.0))


def test_motionless_failure_is_below_one():
    sc = make(start=(0.0, 0.0), horizon=3)
    states = np.zeros((5, 2))  # at the goal, no length, but 4 steps > horizon 3
    assert not verify(sc, states).success
    assert 0.0 < correctness(sc, states) < 1.0


coords = st.floats(-11.0, 11.0, allow_nan=False)
point = st.tuples(coords, coords)


@settings(max_examples=150, deadline=None)
@given(st.lists(point, min_size=0, max_size=4), st.booleans(), st.integers(1, 6),
       st.integers(0, 60), st.booleans())
def test_correctness_in_unit_interval_and_one_iff_success(waypoints, to_goal, per_seg, horizon, box):
    sc = make([BOX], horizon=horizon) if box else make(horizon=horizon)
    pts = [tuple(sc.start)] + waypoints + ([tuple(sc.goal)] if to_goal else [])
    states = polyline(pts, per_seg) if len(pts) > 1 else sc.start[None]
    v = verify(sc, states)
    c = correctness(sc, states, verification=v)
    event(f"success={v.success}")
    assert 0.0 < c <= 1.0
    assert (c == 1.0) == v.success
    assert c == correctness(sc, states)


# ---------------------------------------------------------------- difficulty
def test_difficulty_hand_computation():
    sc = make([[1.0, 1.0, 3.0, 2.0]])  # area 2 of 400; midpoint (2.5, 2.5) is 0.5 above it
    # 2/400 / 0.5 * (1 + ln 901) * (1 + 1/0.5) * (1 + 1/0.25) = 0.01 * 7.8035053 * 3 * 5
    assert difficulty(sc, eps=0.0) == pytest.approx(1.1705258, rel=1e-7)
    assert difficulty(sc) == pytest.approx(1.1705258, rel=1e-5)  # ε shifts it by ~6.5e-6
    # a larger safety margin caps at 10 only below 0.1; 0.5 gives factor 3 instead of 5
    assert difficulty(sc, safe_margin=0.5) == pytest.approx(1.1705258 * 3 / 5, rel=1e-5)
    tight = make([[1.0, 1.0, 3.0, 2.0]], goal_tol=0.01)  # 1/0.01 = 100 -> capped at 10
    assert difficulty(tight) == pytest.approx(1.1705258 * 11 / 3, rel=1e-5)


def test_difficulty_edge_cases():
    assert difficulty(make()) == 0.0
    inside = make([[2.0, 2.0, 3.0, 3.0]])  # midpoint (2.5, 2.5) inside: d_clear clipped to 0
    expected = (1.0 / 400) / 1e-6 * (1 + math.log(901)) * 3 * 5
    assert difficulty(inside) == pytest.approx(expected, rel=1e-5)
    more = make([[1.0, 1.0, 3.0, 2.0], [-8.0, -8.0, -6.0, -6.0]])
    assert difficulty(more) > difficulty(make([[1.0, 1.0, 3.0, 2.0]]))


# ---------------------------------------------------------------- SPARC
def test_sparc_minjerk_reference_value_and_invariance():
    assert -1.45 < SPARC_MINJERK < -1.35
    for duration, fs in [(1.5, 1 / 0.075), (4.0, 1 / 0.075), (13.7, 1 / 0.075), (67.5, 1 / 0.075),
                         (3.3, 20.0), (10.0, 50.0), (2.0, 100.0), (0.7, 500.0)]:
        n = int(round(duration * fs))
        value = sparc(minimum_jerk_speed(n, duration), fs)
        assert value == pytest.approx(SPARC_MINJERK, rel=1e-3), (duration, fs)


def test_sparc_is_amplitude_invariant_and_penalises_chatter():
    fs = 1 / 0.075
    v = minimum_jerk_speed(200, 200 / fs)
    assert sparc(3.7 * v, fs) == pytest.approx(sparc(v, fs), rel=1e-12)
    t = np.arange(v.size) / fs
    chatter = v * (1 + 0.3 * np.sin(2 * np.pi * 2.5 * t))
    assert sparc(chatter, fs) < 1.2 * SPARC_MINJERK  # at least 20 % longer arc
    # a ripple whose spectral line stays under amp_th (relative 0.05) is ignored, by design
    ripple = v * (1 + 0.05 * np.sin(2 * np.pi * 2.5 * t))
    assert sparc(ripple, fs) == pytest.approx(sparc(v, fs), rel=1e-3)
    with pytest.raises(ValueError):
        sparc(np.zeros(10), fs)
    with pytest.raises(ValueError):
        sparc(np.array([]), fs)


# ---------------------------------------------------------------- quality
@pytest.mark.parametrize("duration, dt", [(3.0, 0.075), (7.5, 0.075), (20.0, 0.075), (60.0, 0.075),
                                          (5.0, 0.02), (12.0, 0.01)])
def test_minimum_jerk_trajectory_scores_eta_smooth_one(duration, dt):
    sc = make(dt=dt)
    qs = quality(sc, minjerk_line(sc, duration))
    assert abs(SPARC_MINJERK / qs.sparc - 1.0) < 1e-3
    assert qs.eta_smooth == pytest.approx(1.0, abs=1e-3)
    assert qs.eta_path == pytest.approx(1.0, abs=1e-9) and qs.eta_clear == 1.0
    assert qs.q == pytest.approx(1.0, abs=1e-3)


def test_chatter_lowers_eta_smooth():
    sc = make()
    states = minjerk_line(sc, 10.0)
    base = quality(sc, states).eta_smooth
    normal = np.array([1.0, -1.0]) / math.sqrt(2)
    zigzag = states + 0.03 * ((-1.0) ** np.arange(len(states)))[:, None] * normal
    zigzag[0], zigzag[-1] = states[0], states[-1]
    noisy = quality(sc, zigzag).eta_smooth
    assert base > 0.999 and noisy < 0.8 * base


def test_straight_path_on_empty_map_has_eta_path_one():
    sc = make()  # ref_length NaN: the route is the straight line
    for states in (polyline([sc.start, sc.goal], 40), polyline([sc.start, (0.3, 0.3)], 37)):
        qs = quality(sc, states)
        assert qs.ref_source == "route"
        assert abs(qs.path_ratio - 1.0) <= 1e-9 and abs(qs.eta_path - 1.0) <= 1e-9
    detour = polyline([sc.start, (5, 0), sc.goal], 20)
    assert quality(sc, detour).eta_path == pytest.approx(math.hypot(5, 5) / 10.0)
    given_ref = make(ref_length=math.hypot(5, 5))
    assert quality(given_ref, detour).ref_source == "scenario"
    assert quality(given_ref, detour, ref_length=5.0).eta_path == pytest.approx(0.5)


def tangent_path_around_corner(r: float, m: int = 64) -> tuple[np.ndarray, float]:
    """The exact shortest path from (5, 5) to (0, 0) around BOX's top-left corner for a
    disc of radius r: two tangents and an arc (a circumscribed polygon of m sides),
    and its analytic length sqrt(|cs|²−r²) + sqrt(|cg|²−r²) + r·(π − θ + asin(r/|cs|) + asin(r/|cg|))."""
    s, g, c = np.array([5.0, 5.0]), np.array([0.0, 0.0]), np.array([1.5, 3.5])
    centre = np.array([2.5, 2.5])

    def tangent(p):
        d = np.linalg.norm(p - c)
        u = (p - c) / d
        cands = []
        for sign in (1, -1):
            a = sign * math.acos(r / d)
            rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
            cands.append(c + r * rot @ u)
        return max(cands, key=lambda q: np.linalg.norm(q - centre))  # the side away from the box

    ts, tg = tangent(s), tangent(g)
    a0, a1 = (math.atan2(*(q - c)[::-1]) for q in (ts, tg))
    phi = (a1 - a0 + math.pi) % (2 * math.pi) - math.pi
    angles = a0 + (np.arange(m) + 0.5) * phi / m
    arc = c + (r / math.cos(phi / m / 2)) * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    pts = np.vstack([s, ts, arc, tg, g])
    ds, dg = np.linalg.norm(s - c), np.linalg.norm(g - c)
    theta = math.acos(np.dot(s - c, g - c) / (ds * dg))
    exact = math.sqrt(ds**2 - r**2) + math.sqrt(dg**2 - r**2) + r * (math.pi - theta + math.asin(r / ds) + math.asin(r / dg))
    return pts, exact


def test_near_optimal_path_scores_eta_path_near_one():
    pts, exact = tangent_path_around_corner(R * (1 + 1e-6))
    states = polyline(pts, 4)
    v = verify(ONE_BOX, states)
    assert v.success and v.min_clearance < 1e-5
    assert reference_route(ONE_BOX).length == pytest.approx(exact, rel=6e-3)
    assert v.path_length == pytest.approx(exact, rel=1e-5)
    qs = quality(ONE_BOX, states, verification=v)
    assert abs(qs.path_ratio - 1.0) < 6e-3


def corner_waypoint():
    """A point just outside a corner of BOX, in that corner's exterior quadrant: paths
    through such points are often collision-free and some are nearly shortest."""
    corners = np.array([[1.5, 1.5], [3.5, 1.5], [3.5, 3.5], [1.5, 3.5]])
    quadrant = np.array([math.pi, 1.5 * math.pi, 0.0, 0.5 * math.pi])
    return st.tuples(st.integers(0, 3), st.floats(0.0, 0.5 * math.pi), st.floats(R, R + 1.0)).map(
        lambda t: tuple(corners[t[0]] + t[2] * np.array([math.cos(quadrant[t[0]] + t[1]),
                                                           math.sin(quadrant[t[0]] + t[1])])))


def random_path():
    return st.lists(st.one_of(corner_waypoint(), corner_waypoint(), point), min_size=1, max_size=3).map(
        lambda w: np.array([tuple(ONE_BOX.start)] + w + [tuple(ONE_BOX.goal)]))


def near_shortest_path():
    """The tangent path around either route-side corner, for a disc up to 4x larger
    and with a coarse or fine arc: ratios from ~0.8 up to 1."""
    return st.tuples(st.floats(1e-6, 3.0), st.booleans(), st.integers(1, 64)).map(
        lambda t: tangent_path_around_corner(R * (1 + t[0]), t[2])[0][:, ::-1 if t[1] else 1])


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(st.one_of(random_path(), near_shortest_path()), st.integers(1, 5))
def test_eta_path_never_exceeds_reference_for_collision_free_paths(pts, per_seg):
    states = polyline(pts, per_seg)
    v = verify(ONE_BOX, states)
    assume(v.collision_free)
    qs = quality(ONE_BOX, states, verification=v)
    event(f"path_ratio>0.95: {qs.path_ratio > 0.95}")
    assert qs.path_ratio <= 1.0 + 0.02


@settings(max_examples=100, deadline=None)
@given(st.lists(point, min_size=0, max_size=5), st.integers(1, 8), st.booleans())
def test_quality_components_are_defined_and_in_range(waypoints, per_seg, box):
    sc = ONE_BOX if box else make()
    pts = [tuple(sc.start)] + waypoints
    states = polyline(pts, per_seg) if len(pts) > 1 else sc.start[None]
    qs = quality(sc, states)
    for x in (qs.q, qs.eta_path, qs.eta_smooth, qs.eta_clear):
        assert ETA_MIN <= x <= 1.0 and not math.isnan(x)


def test_degenerate_trajectories_have_defined_quality():
    sc = ONE_BOX
    for states in (sc.start[None], np.vstack([sc.start, sc.start]), np.repeat(sc.start[None], 30, axis=0),
                   np.vstack([sc.start, sc.start + 0.1]), np.vstack([sc.start, [np.nan, 0.0]])):
        qs = quality(sc, states)
        assert all(ETA_MIN <= x <= 1.0 for x in (qs.q, qs.eta_path, qs.eta_smooth, qs.eta_clear))
    inside = np.array([[2.0, 2.0], [2.5, 2.5]])  # collided: the clearance floors at 1e-6
    sc2 = make([BOX], start=(2.0, 2.0))
    assert quality(sc2, inside).eta_clear == ETA_MIN


# ---------------------------------------------------------------- evaluate_rollout
def rollout(states, status="reached", error="") -> Rollout:
    states = np.asarray(states, float).reshape(-1, 2)
    return Rollout(states, np.zeros((max(len(states) - 1, 0), 2)), status, "test", error=error)


def test_evaluate_rollout_does_not_trust_the_planner():
    sc = make([[2.57, 1.0, 4.0, 2.43]])
    row = evaluate_rollout(sc, rollout(polyline([sc.start, sc.goal], 5)))
    assert set(row) == set(ROLLOUT_COLUMNS)
    assert row["status"] == "reached" and row["success"] is False and row["reached_goal"] is True
    assert row["collision_free"] is False and "obstacle contact" in row["error"]
    assert all(math.isnan(row[k]) for k in ("quality", "eta_path", "eta_smooth", "eta_clear"))
    assert 0.0 < row["correctness"] < 1.0 and row["steps"] == 5


def test_evaluate_rollout_success_row():
    sc = make()
    states = minjerk_line(sc, 8.0, end=(0.2, 0.2))
    row = evaluate_rollout(sc, rollout(states, status="timeout", error="budget"))
    assert row["success"] is True and row["correctness"] == 1.0 and row["status"] == "timeout"
    assert row["error"] == "budget"
    assert row["eta_path"] == pytest.approx(1.0, abs=1e-9) and row["eta_clear"] == 1.0
    assert row["quality"] == pytest.approx(1.0, abs=1e-3)
    assert row["path_length"] == pytest.approx(math.hypot(4.8, 4.8))
    assert row["final_goal_error"] == pytest.approx(math.hypot(0.2, 0.2)) and row["min_clearance"] == math.inf


def test_evaluate_rollout_without_states():
    sc = make()
    row = evaluate_rollout(sc, rollout(np.zeros((0, 2)), status="error", error="boom"))
    assert row["success"] is False and row["steps"] == 0 and row["status"] == "error"
    assert "boom" in row["error"] and "no usable states" in row["error"]
    assert 0.0 < row["correctness"] < 1.0
