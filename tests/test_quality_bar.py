"""The S1 comfort preference and the MC's quality bar (threshold, clearance
floor, S2 polish or escalation).  Defaults change nothing (a stored sample written by
code without them, commit 64eceb9); the preference never admits a step the hard test rejects; a
polish is returned only when it verifies and scores higher."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dualmp.geometry import in_bounds, segment_rect_distance
from dualmp.metrics import quality, verify
from dualmp.planners import dual as dualmod
from dualmp.planners.cbf import CBFPlanner
from dualmp.planners.dual import DualPlanner
from dualmp.planners.neural import NeuralPlanner, SafetyFilter
from dualmp.planners.polish import PolishResult, low_clearance_stretches, polish, PolishSettings
from dualmp.rollout import Rollout

import quality_sample

from conftest import mc_settings, s1_options
from test_dual import AROUND, THROUGH, Scripted, scenario, s1
from test_neural import _next, _random_policy, _random_scene
from s1_helpers import box_scenario

SAMPLE = Path(__file__).parent / "data" / "quality_sample.npz"

# Along the box's top side (y = 3.2) at a centre distance of 0.26 m: verified, but the
# disc's gap is 1 cm, so eta_clear = 0.04 and Q is low.
SKIM = np.vstack([np.linspace([5, 5], [5, 3.46], 8), np.linspace([5, 3.46], [1.0, 3.46], 25)[1:],
                  np.linspace([1.0, 3.46], [0.0, 0.0], 20)[1:]])


def test_skim_is_verified_but_poor():
    sc = scenario()
    v = verify(sc, SKIM)
    assert v.success and 0.0 < v.min_clearance < 0.02
    assert quality(sc, SKIM).q < 0.45
    (a, b), = low_clearance_stretches(sc, SKIM, 0.2)  # one stretch, along the box's top side
    gap = segment_rect_distance(SKIM[:-1], SKIM[1:], sc.obstacles).min(axis=1) - sc.body_radius
    assert gap[a] < 0.2 and gap[b] < 0.2 and gap[a - 1] >= 0.2 and gap[b + 1] >= 0.2 and 7 <= a < b <= 30
    assert low_clearance_stretches(sc, SKIM, 0.005) == []


# ---------------------------------------------------------------- defaults change nothing
def test_defaults_reproduce_the_stored_sample():
    """tau = 0 (with the polish action chosen, so only the threshold keeps it off) and the
    comfort preference off: every non-timing result and every state is as code without
    them (commit 64eceb9) wrote them (tests/quality_sample.py).  Discrete results exactly; floats to 1e-3:
    the S1 network's rounding depends on the CPU's kernels (the file was written on another
    machine; on an AMD EPYC the largest difference is 1.4e-4 m of path length)."""
    stored = np.load(SAMPLE)
    now = quality_sample.sample({"comfort_margin": 0.0},
                                {"quality_threshold": 0.0, "clearance_floor": 0.0, "quality_action": "polish"})
    assert sorted(now) == sorted(stored.files)
    for key, value in now.items():
        if value.dtype == object or value.dtype.kind in "biu":
            v = value.astype(str) if value.dtype == object else value
            np.testing.assert_array_equal(v, stored[key], err_msg=key)
        else:
            np.testing.assert_allclose(value, stored[key], rtol=1e-3, atol=1e-3, err_msg=key)


# ---------------------------------------------------------------- the comfort preference
@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 100_000), ux=st.floats(-3, 3), uy=st.floats(-3, 3), comfort=st.floats(0.01, 0.5))
def test_comfort_never_admits_what_the_hard_test_rejects(seed, ux, uy, comfort):
    sc, x = _random_scene(seed)
    f = SafetyFilter(sc, comfort=comfort)
    u = np.array([ux, uy])
    nxt = _next(sc)

    def hard_ok(c) -> bool:
        xn = nxt(x, np.asarray(c)[None])
        return bool(in_bounds(xn, sc.bounds)[0]
                    and segment_rect_distance(x[None], xn, sc.obstacles).min(initial=np.inf) >= sc.body_radius)

    ok = hard_ok(np.clip(u, -sc.u_max, sc.u_max))
    got = f.choose_comfortable(x, u, nxt, proposal_ok=ok)
    plain = SafetyFilter(sc).choose(x, u, nxt)
    if got is None:  # only when the hard filter has nothing either
        assert plain is None
        return
    assert hard_ok(got) and np.all(np.abs(got) <= sc.u_max)
    if plain is not None and not np.array_equal(got, plain):
        # it differs from the hard filter's choice only by a comfortable candidate
        xn = nxt(x, got[None])
        need = f.comfort_need(f.point_dist(x[None])[0])
        assert segment_rect_distance(x[None], xn, sc.obstacles).min(initial=np.inf) >= need - 1e-12


def test_comfort_keeps_the_margin_where_the_hard_filter_skims():
    sc = box_scenario(3)
    pol = _random_policy(3)
    gaps = {}
    for c in (0.0, 0.2):
        ro = NeuralPlanner(pol, s1_options(capture_radius=4.0, comfort_margin=c)).plan(sc, budget_s=10.0)
        v = verify(sc, ro.states)
        assert v.collision_free  # the hard test still guards every step
        gaps[c] = v.min_clearance
    assert gaps[0.0] < 0.05 < 0.19 < gaps[0.2]


def test_bad_comfort_margin():
    with pytest.raises(ValueError, match="comfort"):
        NeuralPlanner(_random_policy(0), s1_options(comfort_margin=-0.1))


# ---------------------------------------------------------------- the quality bar
def test_bar_off_accepts_any_verified_s1():
    sc = scenario()
    ro, out = DualPlanner(s1(SKIM, "reached", 0.9), Scripted("MPC", AROUND, "reached"),
                          mc_settings()).plan_with_outcome(sc)
    assert out.solved_by == "S1" and not out.below_quality and out.s2_ms == 0.0
    np.testing.assert_array_equal(ro.states, SKIM)


def test_polish_that_verifies_and_scores_higher_is_returned_and_charged_to_s2():
    sc = scenario()
    dp = DualPlanner(s1(SKIM, "reached", 0.9), CBFPlanner(),
                     mc_settings(quality_threshold=0.8, quality_action="polish"))
    ro, out = dp.plan_with_outcome(sc)
    q0 = quality(sc, SKIM).q
    v = verify(sc, ro.states)
    assert out.below_quality and out.polished and out.judged_quality == pytest.approx(q0)
    assert v.success and quality(sc, ro.states).q > q0 and v.min_clearance >= 0.19
    assert out.solved_by == "S1" and ro.source == "S1" and not out.escalated
    assert out.s2_ms > 0 and out.s2_steps > 0 and out.runtime_ms == pytest.approx(out.s1_ms + out.s2_ms)
    np.testing.assert_array_equal(ro.states[:3], SKIM[:3])  # S1's start is kept ...
    np.testing.assert_array_equal(ro.states[-5:], SKIM[-5:])  # ... and so is its tail after the rejoin


def test_a_polish_that_fails_verification_leaves_the_s1_rollout(monkeypatch):
    sc = scenario()
    bad = PolishResult(Scripted("X", THROUGH, "reached").plan(sc), 0.004, 12, 1, "polish: scripted")
    monkeypatch.setattr(dualmod, "polish", lambda *a, **k: bad)
    dp = DualPlanner(s1(SKIM, "reached", 0.9), CBFPlanner(),
                     mc_settings(quality_threshold=0.8, quality_action="polish"))
    ro, out = dp.plan_with_outcome(sc)
    np.testing.assert_array_equal(ro.states, SKIM)
    assert out.below_quality and not out.polished and out.solved_by == "S1" and "not verified" in out.note
    assert out.s2_ms > 0  # the attempt is charged to S2 all the same


class IntoTheBox:
    """A tracking controller that steers at the box: its first step into it fails the polish."""

    def reset(self, scenario, warm_start=None):
        self.sc = scenario

    def track(self, ref, k0, u_prev=None):
        pass

    def control(self, x, t):
        return np.clip(3.0 * (np.array([2.5, 2.5]) - x), -3, 3)


def test_a_tracker_that_collides_fails_the_polish():
    sc = scenario()
    s2 = Scripted("MPC", AROUND, "reached")
    s2.tracking_controller = IntoTheBox
    res = polish(sc, s1(SKIM, "reached").plan(sc), s2, PolishSettings(gap=0.2), 10.0)
    assert res.rollout is None and "not clear" in res.note
    ro, out = DualPlanner(s1(SKIM, "reached"), s2,
                          mc_settings(quality_threshold=0.8, quality_action="polish")).plan_with_outcome(sc)
    np.testing.assert_array_equal(ro.states, SKIM)
    assert out.below_quality and not out.polished and not s2.calls  # polish never calls S2's plan


def test_escalate_returns_s2_only_if_better():
    sc = scenario()
    s2 = Scripted("MPC", AROUND, "reached")
    ro, out = DualPlanner(s1(SKIM, "reached"), s2, mc_settings(quality_threshold=0.8)).plan_with_outcome(sc)
    assert len(s2.calls) == 1 and out.escalated and out.solved_by == "S2"
    np.testing.assert_array_equal(ro.states, AROUND)
    worse = Scripted("MPC", SKIM, "reached")  # below the floor as well, and worse: S1 stands
    ro, out = DualPlanner(s1(AROUND, "reached"), worse, mc_settings(clearance_floor=3.0)).plan_with_outcome(sc)
    assert out.below_quality and out.solved_by == "S1"
    np.testing.assert_array_equal(ro.states, AROUND)


def test_clearance_floor_and_family_thresholds():
    sc = scenario("LS")
    q_around = quality(sc, AROUND).q
    dp = DualPlanner(s1(AROUND, "reached"), Scripted("MPC", SKIM, "reached"),
                     mc_settings(quality_threshold=0.99, family_thresholds={"LS": 0.0}))
    assert dp.tau("LS") == 0.0 and dp.tau("DC") == 0.99 and not dp.quality_bar_on("LS")
    ro, out = dp.plan_with_outcome(sc)
    assert not out.below_quality and np.isnan(out.judged_quality)
    # a floor above AROUND's gap: it is judged, S2's SKIM is below the floor too and worse
    dp = DualPlanner(s1(AROUND, "reached"), Scripted("MPC", SKIM, "reached"), mc_settings(clearance_floor=5.0))
    ro, out = dp.plan_with_outcome(sc)
    assert out.below_quality and out.judged_quality == pytest.approx(q_around)
    np.testing.assert_array_equal(ro.states, AROUND)


def test_invalid_quality_settings():
    for kw in ({"quality_threshold": 1.5}, {"family_thresholds": {"LS": -0.1}}, {"clearance_floor": -1.0},
               {"quality_action": "retry"}, {"polish_gap": 0.0}, {"polish_steps": 0}):
        with pytest.raises(ValueError):
            mc_settings(**kw)


def test_detour_monitor_stops_wandering_but_not_a_detour_along_the_route():
    from dualmp.planners.handover import DetourMonitor
    from dualmp.routing import RouteProgress

    route = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])  # 20 m with a corner
    along = DetourMonitor(RouteProgress(route), 0.6, route[0])
    pts = np.vstack([np.linspace(route[0], route[1], 50), np.linspace(route[1], route[2], 50)[1:]])
    assert not any(along(4 * (i + 1), p) for i, p in enumerate(pts))
    # 4 m along, then circling there (radius 1 m, best point 5 m): driven + 15 m > 20 / 0.6 after ~14 m of circling
    lost = DetourMonitor(RouteProgress(route), 0.6, route[0])
    circ = [(4.0 + np.sin(a), 1.0 - np.cos(a)) for a in np.linspace(0, 40, 400)]
    path = [(x, 0.0) for x in np.linspace(0.2, 4.0, 20)] + circ
    stops = [k for k, p in enumerate(path) if lost(4 * (k + 1), p)]
    assert stops and 20 + 135 <= stops[0] <= 20 + 155 and "eta_path" in lost(10**6, path[-1])
    with pytest.raises(ValueError):
        DetourMonitor(RouteProgress(route), 1.0, route[0])
    with pytest.raises(ValueError):
        mc_settings(path_floor=1.0)


class Circler:
    """A scripted S1 that circles (radius 0.8 m) near the start: the wandering the path floor stops."""

    name, L = "NN", 20

    def plan(self, sc, budget_s=60.0, warm_start=None):
        return self.rollout(sc, budget_s)

    def rollout(self, sc, budget_s=60.0, history=None, u_prev=None, monitor=None):
        c = sc.start + np.array([0.0, -0.8])
        xs, status = [sc.start.copy()], "timeout"
        for t in range(1, sc.horizon + 1):
            if monitor is not None and t % 4 == 0 and monitor(t, xs[-1]):
                status = "stalled"
                break
            a = 0.2 * t
            xs.append(c + 0.8 * np.array([np.sin(a), np.cos(a)]))
        S = np.array(xs)
        return Rollout(S, np.diff(S, axis=0) / sc.dt, status, "NN", 0.0, {}, "", "S1", 0.5)


@pytest.mark.parametrize("handover", ["restart", "interleave"])
def test_the_path_floor_stops_a_wandering_s1(handover):
    sc = scenario()
    sc.horizon = 400
    runs = {}
    for floor in (0.0, 0.6):
        ro, out = DualPlanner(Circler(), CBFPlanner(),
                              mc_settings(handover=handover, path_floor=floor)).plan_with_outcome(sc)
        assert out.solved_by == "S2" and verify(sc, ro.states).success
        runs[floor] = out
    # without the floor the circler runs out the horizon; with it, it is stopped (driven + the
    # route's rest > the route / 0.6 after about 6 m of circling) and S2 takes over
    assert runs[0.0].s1_status == "timeout" and runs[0.6].s1_status == "stalled"


class CircleThenReach(Circler):
    """Circles for 80 steps, then drives clear of the box to the goal: a verified but wandering rollout."""

    def rollout(self, sc, budget_s=60.0, history=None, u_prev=None, monitor=None):
        c = sc.start + np.array([0.0, -0.8])
        xs = [sc.start.copy()] + [c + 0.8 * np.array([np.sin(0.2 * t), np.cos(0.2 * t)]) for t in range(1, 81)]
        for w in (np.array([5.0, 0.0]), sc.goal):
            n = int(np.ceil(np.linalg.norm(w - xs[-1]) / 0.15))
            xs += list(np.linspace(xs[-1], w, n + 1)[1:])
        status, why = "reached", ""
        for t in range(4, len(xs), 4):
            why = monitor(t, xs[t]) if monitor is not None else ""
            if why:  # stopped as NeuralPlanner stops: status stalled, the monitor's reason as the error
                xs, status = xs[: t + 1], "stalled"
                break
        S = np.array(xs)
        return Rollout(S, np.diff(S, axis=0) / sc.dt, status, "NN", 0.0, {}, why, "S1", 0.5)


def test_when_s2_fails_after_the_path_floor_stopped_s1_the_unmonitored_s1_is_returned():
    sc = scenario()
    s2 = Scripted("CBF", THROUGH, "collided")
    ro, out = DualPlanner(CircleThenReach(), s2, mc_settings(handover="restart", path_floor=0.6)).plan_with_outcome(sc)
    assert out.s1_status == "stalled" and out.escalated and len(s2.calls) == 1
    assert out.solved_by == "S1" and verify(sc, ro.states).success and "rerun unmonitored" in out.note
