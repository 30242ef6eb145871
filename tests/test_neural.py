"""S1 planner: the safety filter never admits a colliding segment; rollouts verify."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from dualmp.dynamics import Drift, step_np
from dualmp.geometry import in_bounds, path_clearance, segment_rect_distance
from dualmp.learning.demos import demos_frame
from dualmp.learning.model import ModelConfig, S1Policy
from dualmp.planners.neural import NeuralPlanner, SafetyFilter
from dualmp.scenario import Scenario

from conftest import s1_options
from s1_helpers import DRIFTS, box_scenario, pursuit_demos


def _random_scene(seed: int) -> tuple[Scenario, np.ndarray]:
    """Boxes around a free state x, often close to it (so the filter has work)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-9.5, 9.5, 2)
    rects = []
    for _ in range(rng.integers(1, 7)):
        c = x + rng.normal(0, 1.0, 2)
        h = rng.uniform(0.1, 1.5, 2)
        rects.append([c[0] - h[0], c[1] - h[1], c[0] + h[0], c[1] + h[1]])
    rects = np.array(rects)
    sd = segment_rect_distance(x[None], x[None], rects)[0]
    rects = rects[sd >= 0.26]  # the robot disc must start free
    sc = Scenario(bounds=(-10, 10, -10, 10), start=x, goal=rng.uniform(-9, 9, 2), obstacles=rects,
                  drift=DRIFTS[seed % 4])
    return sc, x


def _next(sc):
    return lambda x, us: step_np(x[None], us, sc.coef, sc.dt, sc.u_max)


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 100_000), ux=st.floats(-3, 3), uy=st.floats(-3, 3))
def test_filter_never_returns_a_colliding_control(seed, ux, uy):
    sc, x = _random_scene(seed)
    f = SafetyFilter(sc)
    u = f.choose(x, np.array([ux, uy]), _next(sc))
    tiers, _ = f.candidates(x, np.array([ux, uy]))
    allc = np.concatenate(tiers)
    xn_all = _next(sc)(x, allc)
    exact_ok = in_bounds(xn_all, sc.bounds) & (
        segment_rect_distance(np.repeat(x[None], len(allc), 0), xn_all, sc.obstacles).min(axis=1, initial=np.inf)
        >= sc.body_radius)
    if u is None:
        assert not exact_ok.any()  # "no admissible control" only when none of the candidates is
        return
    xn = _next(sc)(x, u[None])
    assert in_bounds(xn, sc.bounds)[0]
    assert segment_rect_distance(x[None], xn, sc.obstacles).min(initial=np.inf) >= sc.body_radius
    assert np.all(np.abs(u) <= sc.u_max)


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 100_000))
def test_fast_admissibility_equals_the_exact_check(seed):
    sc, x = _random_scene(seed)
    rng = np.random.default_rng(seed + 1)
    xn = x[None] + rng.normal(0, 0.4, (64, 2))
    f = SafetyFilter(sc)
    exact = in_bounds(xn, sc.bounds) & (
        segment_rect_distance(np.repeat(x[None], 64, 0), xn, sc.obstacles).min(axis=1, initial=np.inf)
        >= sc.body_radius + 1e-9)
    np.testing.assert_array_equal(f.admissible(x, xn), exact)


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 100_000), crowd=st.booleans())
def test_one_segment_scalar_admissibility_equals_admissible(seed, crowd):
    """``admissible_one`` (the capture test) decides as ``admissible`` on one segment, also
    with more than 16 rectangles near it (where it hands over to ``admissible``)."""
    sc, x = _random_scene(seed)
    rng = np.random.default_rng(seed + 2)
    if crowd:  # a row of 40 small boxes 0.3 m beside x: many near a segment along it
        c = x[None] + np.stack([np.linspace(-1.5, 1.5, 40), np.full(40, 0.3)], 1)
        sc = sc.__class__(bounds=sc.bounds, start=x, goal=sc.goal, drift=sc.drift,
                          obstacles=np.concatenate([c - 0.02, c + 0.02], 1))
    f = SafetyFilter(sc)
    da = f.point_dist_list(float(x[0]), float(x[1]))
    for xn in x[None] + rng.normal(0, 0.8, (32, 2)):
        want = bool(f.admissible(x, xn[None], np.array([da]))[0])
        assert f.admissible_one(float(x[0]), float(x[1]), float(xn[0]), float(xn[1]), da) == want


def test_filter_tier_order_prefers_the_prediction_then_small_rotations():
    # a wall right of the robot: moving +x is blocked, ±15° … are tried first
    sc = Scenario(bounds=(-10, 10, -10, 10), start=(0, 0), goal=(5, 0), obstacles=[[0.3, -3, 1.0, 3]],
                  drift=Drift("sink", a=0.0, b=0.0, shear=0.0))
    f = SafetyFilter(sc)
    x = np.array([0.0, 0.0])
    free = f.choose(x, np.array([0.0, 3.0]), _next(sc))  # moving along the wall is admissible as is
    np.testing.assert_allclose(free, [0.0, 3.0])
    u = f.choose(x, np.array([3.0, 0.0]), _next(sc))
    # a step of 0.225·cos θ toward the wall (gap 0.3, radius 0.25) needs cos θ ≤ 0.22: the
    # smallest admissible rotation in the ±15° grid is ±90°, chosen before any scaling
    np.testing.assert_allclose(np.abs(u), [0.0, 3.0], atol=1e-12)
    u = f.choose(x, np.array([1.0, 0.0]), _next(sc))  # slow: 0.075·cos θ ≤ 0.05 from θ ≈ 48°: ±60°
    assert abs(abs(np.degrees(np.arctan2(u[1], u[0]))) - 60) < 1e-9
    xn = _next(sc)(x, u[None])
    assert segment_rect_distance(x[None], xn, sc.obstacles).min() >= sc.body_radius


def _random_policy(seed: int) -> S1Policy:
    torch.manual_seed(seed)
    m = S1Policy(ModelConfig())
    with torch.no_grad():
        m.du_std.fill_(2.0)  # untrained but lively: large random control changes
    return m


def test_rollouts_of_an_untrained_policy_never_collide():
    """Whatever the network proposes, the filtered rollout stays collision-free and the
    reported status agrees with an independent check of the returned trajectory."""
    for i in range(6):
        sc = box_scenario(i)
        ro = NeuralPlanner(_random_policy(i), s1_options()).plan(sc, budget_s=10.0)
        assert ro.source == "S1" and ro.solver == "NN"
        assert ro.status in ("reached", "timeout", "stalled", "infeasible"), (ro.status, ro.error)
        assert len(ro.states) == ro.steps + 1
        if ro.steps:
            assert path_clearance(ro.states, sc.obstacles).min() >= sc.body_radius
            assert in_bounds(ro.states, sc.bounds).all()
            np.testing.assert_allclose(ro.states[1:], step_np(ro.states[:-1], ro.controls, sc.coef, sc.dt, sc.u_max),
                                       atol=1e-12)
        assert 0.0 <= ro.confidence <= 1.0
        reached = np.linalg.norm(ro.states[-1] - sc.goal) <= sc.goal_tol
        assert (ro.status == "reached") == reached


def test_a_policy_trained_on_demonstrations_reaches_the_goal():
    """End to end on the training scenarios themselves: a briefly trained policy with
    the filter solves most of them (the reached ones are strictly verified)."""
    from dualmp.learning.train import train_model

    df, scs = pursuit_demos(6)
    ck = train_model(df, scs, {"epochs": 25, "val_fraction": 0.0, "seed": 1})
    planner = NeuralPlanner(ck, s1_options())
    res = [planner.plan(sc) for sc in scs.values()]
    assert sum(r.status == "reached" for r in res) >= 4, [r.status for r in res]
    for r, sc in zip(res, scs.values()):
        if r.status == "reached":
            assert path_clearance(r.states, sc.obstacles).min() >= sc.body_radius
            assert r.confidence > 0.5


def test_budget_and_demos_frame():
    sc = box_scenario(0)
    ro = NeuralPlanner(_random_policy(0), s1_options()).plan(sc, budget_s=0.0)
    assert ro.status == "timeout" and ro.steps == 0
    ro = NeuralPlanner(_random_policy(0), s1_options()).plan(sc)
    ro.status = "reached"
    df = demos_frame(sc, ro, "cbf")
    assert len(df) == ro.steps and list(df.step) == list(range(ro.steps))
    np.testing.assert_array_equal(df[["x_next", "y_next"]].to_numpy()[:-1], df[["x", "y"]].to_numpy()[1:])
    np.testing.assert_array_equal(df[["ux", "uy"]].to_numpy(), ro.controls)


def test_escape_tier_frees_a_robot_pinned_by_drift():
    """Drift of 2.5 m/s toward a wall 0.05 m away and a slow proposal: every paper tier
    (rotations and scalings of the proposal, the goal-directed control behind the wall,
    zero) collides; only a full-authority control away from the wall is admissible."""
    sc = Scenario(bounds=(-10, 10, -10, 10), start=(0, 1), goal=(5, 1), obstacles=[[0.3, -3, 1.0, 3]],
                  drift=Drift("sink", a=0.0, b=0.0, shear=0.0))
    sc._cache["coef"] = np.array([0.0, 0.0, 0.0, 2.5, 0.0, 0.0])  # f = (2.5·y, 0): 2.5 m/s at y = 1
    x, u = np.array([0.0, 1.0]), np.array([-0.3, 0.0])
    assert SafetyFilter(sc, escape=False).choose(x, u, _next(sc)) is None
    v = SafetyFilter(sc, escape=True).choose(x, u, _next(sc))
    assert v is not None and v[0] == -sc.u_max
    xn = _next(sc)(x, v[None])
    assert segment_rect_distance(x[None], xn, sc.obstacles).min() >= sc.body_radius


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 1_000_000))
def test_scalar_segment_test_agrees_with_the_exact_distance(seed):
    from dualmp.planners.neural import segment_hits

    rng = np.random.default_rng(seed)
    c, h = rng.uniform(-2, 2, 2), rng.uniform(0.05, 1.5, 2)
    rect = np.array([c[0] - h[0], c[1] - h[1], c[0] + h[0], c[1] + h[1]])
    a = rng.uniform(-3, 3, 2)
    b = a + (rng.normal(0, 0.3, 2) if seed % 3 else np.zeros(2))  # some degenerate segments
    r = 0.25
    d = float(segment_rect_distance(a[None], b[None], rect[None])[0, 0])
    hit = segment_hits(*a, *b, rect, r)
    if abs(d - r) > 1e-9:  # away from the tie the two must agree exactly
        assert hit == (d < r), (d, hit)
    else:
        assert hit  # conservative at the tie


def test_stall_rules():
    """A policy that never changes its (zero) control drifts into the sink and rests
    there: the movement rule stops it; the optional progress rule stops it sooner."""
    m = S1Policy(ModelConfig())
    with torch.no_grad():
        for p in m.parameters():
            p.zero_()
    sc = Scenario(bounds=(-10, 10, -10, 10), start=(-5, -5), goal=(8, 8), obstacles=np.zeros((0, 4)),
                  drift=Drift("sink", a=0.8, b=0.8, shear=0.0))
    a = NeuralPlanner(m, s1_options()).plan(sc)
    b = NeuralPlanner(m, s1_options(progress_window=40)).plan(sc)
    assert a.status == b.status == "stalled"
    assert "moved less than" in a.error and "no progress" in b.error
    assert b.steps < a.steps and np.allclose(a.controls, 0.0)


def test_terminal_capture_steers_straight_in_when_the_goal_is_in_clear_view():
    """An untrained policy (random Δu) never lands; with capture it does, by the
    goal-directed control once within the radius, and only with a clear line."""
    from conftest import box_scenario
    from dualmp.learning.model import ModelConfig, S1Policy
    from dualmp.metrics import verify
    from dualmp.planners.neural import NeuralPlanner

    torch.manual_seed(0)
    m = S1Policy(ModelConfig())
    sc = box_scenario((-3, -3, -2, -2))  # the box is off the start-goal line
    sc.start = np.array([1.5, 1.5])  # 2.1 m from the goal, in clear view
    off = NeuralPlanner(m, s1_options()).plan(sc)
    on = NeuralPlanner(m, s1_options(capture_radius=4.0)).plan(sc)
    assert on.status == "reached" and verify(sc, on.states).success
    assert on.stats["captured_steps"] == on.steps > 0 and on.stats["net_evals"] == 0
    assert off.stats["captured_steps"] == 0 and off.stats["net_evals"] > 0
    # behind the box the line of sight is blocked: the network drives
    sc2 = box_scenario()  # box (1.8..3.2)² on the diagonal, start (5, 5)
    sc2.start = np.array([3.6, 3.6])  # 5.1 m out: outside the radius anyway
    assert NeuralPlanner(m, s1_options(capture_radius=4.0)).plan(sc2).stats["net_evals"] > 0
    with pytest.raises(ValueError, match="capture_radius"):
        NeuralPlanner(m, s1_options(capture_radius=-1.0))


def test_s1_planner_options_come_from_config_and_a_bad_key_is_named():
    from dualmp.config import defaults
    from dualmp.configurations import make_planner

    m = S1Policy(ModelConfig())
    from dualmp.learning.train import make_checkpoint, save_checkpoint
    import tempfile, pathlib
    with tempfile.TemporaryDirectory() as d:
        p = pathlib.Path(d) / "m.pt"
        save_checkpoint(make_checkpoint(m, {}, {}), p)
        nn = make_planner("NN", {"s1": {"planner": {"capture_radius": 2.5, "escape": False}}}, str(p))
        assert nn.capture_radius == 2.5 and nn.escape is False
        assert make_planner("NN", {}, str(p)).capture_radius == defaults("s1.planner")["capture_radius"]
        with pytest.raises(ValueError, match="s1.planner.bogus"):
            make_planner("NN", {"s1": {"planner": {"bogus": 1}}}, str(p))


@settings(max_examples=400, deadline=None)
@given(seed=st.integers(0, 1_000_000))
def test_segment_pre_tests_do_not_change_the_answer(seed):
    """segment_hits' cheap pre-tests answer exactly as the full test, also for end
    points placed within a few margins of the pre-tests' thresholds; point_dist_list
    equals point_dist bit for bit."""
    from dualmp.planners.neural import REJECT_MARGIN, _segment_hits_full, segment_hits

    rng = np.random.default_rng(seed)
    c, h = rng.uniform(-20, 20, 2), rng.uniform(0.05, 3.0, 2)
    rect = (c[0] - h[0], c[1] - h[1], c[0] + h[0], c[1] + h[1])
    r = 0.25 + 1e-9
    edges_x = [rect[0] - r, rect[0], rect[2], rect[2] + r, rect[0] - r + 2 * REJECT_MARGIN]
    edges_y = [rect[1] - r, rect[1], rect[3], rect[3] + r, rect[3] + r - 2 * REJECT_MARGIN]
    for _ in range(50):
        a = c + rng.normal(0, 2.0, 2)
        b = a + rng.normal(0, 0.2, 2)
        if rng.random() < 0.5:  # snap end points near a pre-test threshold
            b[0] = rng.choice(edges_x) + rng.choice([-1, 1]) * REJECT_MARGIN * rng.choice([0.0, 0.5, 1.0, 1.5, 1e-6])
        if rng.random() < 0.5:
            b[1] = rng.choice(edges_y) + rng.choice([-1, 1]) * REJECT_MARGIN * rng.choice([0.0, 0.5, 1.0, 1.5, 1e-6])
        if rng.random() < 0.2:  # b near a corner disc's edge
            k, th = rng.integers(4), rng.uniform(0, 2 * np.pi)
            corner = np.array([rect[0] if k in (0, 3) else rect[2], rect[1] if k < 2 else rect[3]])
            rho = r + rng.choice([-1, 1]) * REJECT_MARGIN * rng.choice([0.0, 0.5, 1.0, 1.5, 1e-6])
            b = corner + rho * np.array([np.cos(th), np.sin(th)])
        if rng.random() < 0.2:
            a = b - rng.normal(0, 1e-8, 2)
        args = (float(a[0]), float(a[1]), float(b[0]), float(b[1]), rect, r)
        assert segment_hits(*args) == _segment_hits_full(*args)
        # the callers' end-point test: d(b) < r - REJECT_MARGIN (point_dist_list's operations) is a hit
        cx, cy, hx, hy = 0.5 * (rect[0] + rect[2]), 0.5 * (rect[1] + rect[3]), 0.5 * (rect[2] - rect[0]), 0.5 * (rect[3] - rect[1])
        qx, qy = abs(args[2] - cx) - hx, abs(args[3] - cy) - hy
        qx, qy = (qx if qx > 0.0 else 0.0), (qy if qy > 0.0 else 0.0)
        if math.sqrt(qx * qx + qy * qy) < r - REJECT_MARGIN:
            assert _segment_hits_full(*args)

    sc, x = _random_scene(seed)
    f = SafetyFilter(sc)
    p = x + rng.normal(0, 1.0, 2)
    assert f.point_dist_list(float(p[0]), float(p[1])) == f.point_dist(p[None])[0].tolist()


def _tier_by_tier(f: SafetyFilter, x, u, nxt, need_c, with_u):
    """The filter's search as specified: tier by tier with ``admissible`` (and the same test
    with distance need_c), the best by np.argmin of |c − u| + 1e-3·|x' − g|."""
    tiers, _ = f.candidates(x, u)
    hard_best = None
    for t in tiers[0 if with_u else 1:]:
        xn = nxt(x, t)
        idx = np.flatnonzero(f.admissible(x, xn))
        if not len(idx):
            continue
        def best(i: np.ndarray) -> np.ndarray:
            key = np.sqrt(np.square(t[i] - u[None]).sum(1)) + 1e-3 * np.sqrt(np.square(xn[i] - f.sc.goal[None]).sum(1))
            return t[i[int(np.argmin(key))]]

        if hard_best is None:
            hard_best = best(idx)
            if need_c is None:
                return None, hard_best
        comf = idx[f.admissible(x, xn[idx], None, need_c)]
        if len(comf):
            return best(comf), hard_best
    return None, hard_best


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 100_000), ux=st.floats(-3, 3), uy=st.floats(-3, 3), comfort=st.floats(0.0, 0.6),
       with_u=st.booleans())
def test_scalar_tier_search_equals_the_tier_by_tier_filter(seed, ux, uy, comfort, with_u):
    """``SafetyFilter._search`` (scalar tests on the rectangles near x only) picks what the
    tiers checked one by one with ``admissible`` pick, bit for bit."""
    sc, x = _random_scene(seed)
    f = SafetyFilter(sc, comfort=comfort)
    u = np.array([ux, uy])
    need_c = f.comfort_need(f.point_dist(x[None])[0]) if comfort > 0 else None
    got = f._search(x, u, _next(sc), None, need_c, with_u)
    want = _tier_by_tier(f, x, u, _next(sc), need_c, with_u)
    for g, w in zip(got, want):
        assert (g is None) == (w is None)
        if g is not None:
            assert np.array_equal(g, w)


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 100_000), escape=st.booleans(), far=st.booleans())
def test_late_tiers_equal_the_clipped_tiers(seed, escape, far):
    """``_late_tiers`` (scalar goal-directed control, constant zero and escape tiers) gives
    np.clip(_tier(i)) for tiers 4 … n_tiers − 1 bit for bit, also where the control clips."""
    sc, x = _random_scene(seed)
    f = SafetyFilter(sc, escape=escape)
    rng = np.random.default_rng(seed)
    if far:  # far from the goal: the goal-directed control saturates
        x = x + rng.normal(0, 20.0, 2)
    u = rng.normal(0, 2.0, 2)
    want = [np.clip(f._tier(i, x, u), -sc.u_max, sc.u_max) for i in range(4, f.n_tiers)]
    for _ in range(2):  # the constant tiers are kept after the first call
        sizes, stacked = f._late_tiers(x, u)
        assert sizes == [len(t) for t in want]
        assert np.array_equal(stacked, np.concatenate(want)) and stacked.dtype == np.float64


@settings(max_examples=200, deadline=None)
@given(ux=st.floats(-5, 5), uy=st.floats(-5, 5), seed=st.integers(0, 1000))
def test_early_tiers_equal_the_clipped_tiers(ux, uy, seed):
    """``_early_tiers`` (both rotation tiers in one product, one clip) gives np.clip(_tier(i))
    for tiers 1-3 bit for bit, signed zeros included, and keeps them for a held proposal."""
    sc, _ = _random_scene(seed)
    f = SafetyFilter(sc)
    u = np.array([ux, uy])
    want = [np.clip(f._tier(i, None, u), -sc.u_max, sc.u_max) for i in (1, 2, 3)]
    sizes, stacked = f._early_tiers(u)
    assert sizes == [len(t) for t in want]
    assert np.array_equal(stacked, np.concatenate(want))
    assert np.array_equal(np.signbit(stacked), np.signbit(np.concatenate(want)))
    assert f._early_tiers(u.copy())[1] is stacked


@settings(max_examples=400, deadline=None)
@given(seed=st.integers(0, 100_000), ux=st.floats(-3, 3), uy=st.floats(-3, 3), comfort=st.floats(0.0, 0.6),
       with_u=st.booleans(), near_goal=st.booleans())
def test_the_compiled_search_equals_the_python_search_bit_for_bit(seed, ux, uy, comfort, with_u, near_goal):
    """``_search`` (the candidate tests in ``_filtercore.c``) returns the controls ``_search_py``
    returns, both the comfortable and the admissible one, on scenes crowded around x."""
    sc, x = _random_scene(seed)
    if near_goal:  # the late tiers' goal-directed control and the keys' goal term at short range
        sc = Scenario(bounds=sc.bounds, start=x, goal=x + np.array([0.3, -0.2]), obstacles=sc.obstacles,
                      drift=sc.drift)
    f = SafetyFilter(sc, comfort=comfort)
    u = np.array([ux, uy])
    dx = f.point_dist_list(float(x[0]), float(x[1]))
    for need_c in ([None, f.comfort_need(dx)] if comfort > 0 else [None]):
        got = f._search(x, u, _next(sc), dx, need_c, with_u)
        want = f._search_py(x, u, _next(sc), dx, need_c, with_u)
        for g, w in zip(got, want):
            assert (g is None) == (w is None)
            if g is not None:
                assert np.array_equal(g, w) and g.dtype == w.dtype


def test_a_nan_control_is_searched_by_the_python_scan():
    """A NaN key leaves the compiled search (its order is not argmin's): the answer is the scan's."""
    sc, x = _random_scene(3)
    f = SafetyFilter(sc)
    u = np.array([np.nan, 1.0])
    got = f._search(x, u, _next(sc), None, None, True)
    want = f._search_py(x, u, _next(sc), None, None, True)
    assert (got[1] is None) == (want[1] is None)
    if got[1] is not None:
        assert np.array_equal(got[1], want[1])


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 100_000), ux=st.floats(-3, 3), uy=st.floats(-3, 3), comfort=st.floats(0.0, 0.6))
def test_the_compiled_step_test_equals_admissible(seed, ux, uy, comfort):
    """``step_check`` (the rollout loop's test of the held step) answers as ``admissible`` with
    the hard distance and with ``comfort_need``'s, and returns the end point's distances."""
    from dualmp.native import step_check

    sc, x = _random_scene(seed)
    f = SafetyFilter(sc, comfort=comfort)
    n = _next(sc)(x, np.array([[ux, uy]]))
    if not len(sc.obstacles) or not in_bounds(n, sc.bounds).all():
        return  # the loop calls it for an end point in the workspace, with rectangles
    dx = f.point_dist_list(float(x[0]), float(x[1]))
    half = 0.5 * math.hypot(n[0, 0] - x[0], n[0, 1] - x[1])
    ok, comfortable, db = step_check(float(x[0]), float(x[1]), float(n[0, 0]), float(n[0, 1]), half, dx, f._ch,
                                     f._rects_c, f.need, comfort if comfort > 0 else None, sc.body_radius)
    assert ok == bool(f.admissible(x, n, np.array([dx]))[0])
    if ok:
        assert db == f.point_dist(n)[0].tolist()
        if comfort > 0:
            assert comfortable == bool(f.admissible(x, n, np.array([dx]), need=f.comfort_need(dx))[0])
        else:
            assert comfortable is None
    else:
        assert comfortable is None and db is None
