"""CBF-QP safety filter: reaches goals safely, fails gracefully, times out, and its
barriers and discrete-time guarantee hold."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings, strategies as st

from dualmp.dynamics import Drift, step_np
from dualmp.geometry import in_bounds, path_clearance, signed_distance
from dualmp.planners.base import STATUSES
from dualmp.planners.cbf import (
    CBFController, CBFPlanner, CBFSettings, bench_cbf, cbf_route, distance_h, superellipse_axes, superellipse_h,
)
from dualmp.routing import guidance_route
from dualmp.scenario import Scenario

SINK = Drift("sink", a=0.5, b=0.5, shear=0.2)


def _scenario(obstacles, drift=SINK, start=(5, 5), goal=(0, 0)) -> Scenario:
    return Scenario(bounds=(-10, 10, -10, 10), start=start, goal=goal, obstacles=np.array(obstacles, dtype=float),
                    drift=drift, goal_tol=0.5)


def _strictly_ok(sc: Scenario, states: np.ndarray) -> bool:
    return bool(path_clearance(states, sc.obstacles).min() >= sc.body_radius
                and in_bounds(states, sc.bounds).all()
                and np.linalg.norm(states[-1] - sc.goal) <= sc.goal_tol)


@pytest.mark.parametrize("barrier", ["superellipse", "distance"])
@pytest.mark.parametrize("condition", ["discrete", "continuous"])
def test_one_box_reached_collision_free(barrier: str, condition: str) -> None:
    sc = _scenario([[1.8, 1.8, 3.2, 3.2]])
    ro = CBFPlanner(CBFSettings(barrier=barrier, condition=condition)).plan(sc)
    assert ro.status == "reached", ro.error
    assert _strictly_ok(sc, ro.states)
    # the box sits on the straight line, so the filter must have acted
    assert ro.stats["n_qp"] > 0 and ro.stats["fallbacks"] == 0
    # the executed controls are the ones that produced the states
    for t in (0, len(ro.controls) // 2, len(ro.controls) - 1):
        np.testing.assert_allclose(ro.states[t + 1], step_np(ro.states[t], ro.controls[t], sc.coef, sc.dt, sc.u_max))


def test_walled_off_goal_not_reached_and_safe() -> None:
    walls = [[-1.5, -1.5, 1.5, -1.0], [-1.5, 1.0, 1.5, 1.5], [-1.5, -1.0, -1.0, 1.0], [1.0, -1.0, 1.5, 1.0]]
    sc = _scenario(walls)
    ro = CBFPlanner().plan(sc, budget_s=20.0)
    assert ro.status in ("stalled", "timeout"), (ro.status, ro.error)
    assert path_clearance(ro.states, sc.obstacles).min() >= sc.body_radius  # blocked, but never touched


def test_squeezed_state_is_qp_infeasible_and_falls_back() -> None:
    # a 0.7 m gap: the disc fits (0.35 > 0.25) but both inflated barriers (0.45) are violated
    sc = _scenario([[3.5, 3.0, 4.65, 7.0], [5.35, 3.0, 6.5, 7.0]])
    ctrl = CBFController(CBFSettings(barrier="distance", adapt_margin=False))
    ctrl.reset(sc)
    x = np.array([5.0, 5.0])
    from dualmp.dynamics import drift_np
    A, b, n_obs = ctrl.constraints(x, drift_np(x, sc.coef))
    assert n_obs == 2
    # opposite normals with b1 + b2 > 0: no u at all satisfies both rows
    assert np.allclose(A[0], -A[1]) and b[0] + b[1] > 0
    u = ctrl.control(x, 0)
    assert ctrl.stats["fallbacks"] == 1 and ctrl.stats["slack_used"] + ctrl.stats["brakes"] == 1
    assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= sc.u_max + 1e-9)
    # the relaxed step keeps the disc clear here (it splits the violation evenly)
    assert path_clearance(np.stack([x, step_np(x, u, sc.coef, sc.dt, sc.u_max)]), sc.obstacles).min() >= sc.body_radius


def test_drift_beyond_actuation_is_handled_in_closed_loop() -> None:
    # weak shear at y = 5 pushes +x at ~8 m/s (> u_max = 3) into a wall 0.6 m away
    drift = Drift("weak_shear", a=0.35, b=0.35, shear=0.9)
    sc = _scenario([[5.6, 3.0, 7.0, 7.0]], drift=drift)
    ro = CBFPlanner().plan(sc)
    assert ro.status in STATUSES and ro.status != "error", ro.error
    assert ro.status == "collided"  # physically unavoidable: no control can stop in time
    assert ro.stats["fallbacks"] >= 1


def test_goal_next_to_a_wall_keeps_full_route_clearance() -> None:
    # the goal is 0.3 from a wall: guidance_route narrows everything to ~0.255,
    # cbf_route anchors the goal end instead and keeps 0.45 elsewhere
    sc = _scenario([[0.3, -2.0, 0.8, 2.0], [2.0, 2.0, 3.0, 3.0]])
    narrowed = guidance_route(sc)
    assert narrowed is not None and narrowed.clearance < 0.3
    pts, clearance = cbf_route(sc)
    assert clearance == pytest.approx(0.45)
    np.testing.assert_allclose(pts[0], sc.start)
    np.testing.assert_allclose(pts[-1], sc.goal)
    assert path_clearance(pts[1:-1], sc.obstacles).min() >= 0.45 - 1e-9  # the anchored part
    ro = CBFPlanner().plan(sc)
    assert ro.status == "reached" and _strictly_ok(sc, ro.states)
    assert ro.stats["margin"] == pytest.approx(0.20)


def test_tiny_budget_times_out() -> None:
    ro = CBFPlanner().plan(_scenario([[1.8, 1.8, 3.2, 3.2]]), budget_s=1e-4)
    assert ro.status == "timeout"


def test_bench_rows() -> None:
    sc = _scenario([[1.8, 1.8, 3.2, 3.2]])
    df = bench_cbf([sc])
    assert len(df) == 1 and bool(df.success.iloc[0]) and df.runtime_ms.iloc[0] > 0
    assert df.qp_median_ms.iloc[0] > 0 and df.fallbacks.iloc[0] == 0


# ---------------------------------------------------------------- barrier geometry
RECTS = np.array([[0.0, 0.0, 1.0, 1.0], [-5.0, -5.0, 2.0, -4.4], [2.0, 2.0, 10.0, 10.0]])


def test_superellipse_contains_inflated_rectangles() -> None:
    """Every point within r_body of a rectangle has h ≤ 0, even for the large square
    whose unscaled superellipse would cut the corner."""
    axes = superellipse_axes(RECTS, 0.45, 0.25, 10.0, 0.02)
    rng = np.random.default_rng(0)
    centres = 0.5 * (RECTS[:, :2] + RECTS[:, 2:])
    pts = rng.uniform(-6, 11, size=(30000, 2))
    near = signed_distance(pts, RECTS) <= 0.25
    for i in range(len(RECTS)):
        h = np.array([superellipse_h(p, centres[i:i + 1], axes[i:i + 1], 10.0)[0][0] for p in pts[near[:, i]]])
        assert len(h) > 100 and h.max() <= 0.0
    # the big square needed scaling; the small ones did not
    half = 0.5 * (RECTS[:, 2:] - RECTS[:, :2])
    assert axes[2, 0] > half[2, 0] + 0.45 and np.allclose(axes[:2], half[:2] + 0.45)


@pytest.mark.parametrize("which", ["superellipse", "distance"])
def test_barrier_gradients_match_finite_differences(which: str) -> None:
    axes = superellipse_axes(RECTS, 0.45, 0.25, 10.0, 0.02)
    centres = 0.5 * (RECTS[:, :2] + RECTS[:, 2:])
    fn = (lambda x: superellipse_h(x, centres, axes, 10.0)) if which == "superellipse" else (lambda x: distance_h(x, RECTS, 0.45))
    rng = np.random.default_rng(1)
    for x in rng.uniform(-7, 11, size=(30, 2)):
        if signed_distance(x[None], RECTS).min() < 0.05:
            continue
        h, g = fn(x)
        e = 1e-6
        num = np.stack([(fn(x + [e, 0])[0] - fn(x - [e, 0])[0]) / (2 * e),
                        (fn(x + [0, e])[0] - fn(x - [0, e])[0]) / (2 * e)], axis=1)
        np.testing.assert_allclose(g, num, atol=1e-5)


@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(
    x=st.floats(-1.5, 2.5), y=st.floats(-1.5, 2.5),
    barrier=st.sampled_from(["superellipse", "distance"]),
    condition=st.sampled_from(["discrete", "continuous"]),
    regime=st.sampled_from(["sink", "rotate_cw"]),
)
def test_feasible_step_keeps_swept_disc_clear(x: float, y: float, barrier: str, condition: str, regime: str) -> None:
    """The discrete-time guarantee: whenever the hard QP is feasible, the executed
    segment keeps the exact distance ≥ r_body (convex barrier, exact Euler model)."""
    drift = SINK if regime == "sink" else Drift("rotate_cw", damp=0.5, omega=1.9)
    sc = _scenario([[0.0, 0.0, 1.0, 1.0]], drift=drift, start=(x, y), goal=(-4.0, -4.0))
    state = np.array([x, y])
    ctrl = CBFController(CBFSettings(barrier=barrier, condition=condition, gamma=1.0 / sc.dt, adapt_margin=False))
    ctrl.reset(sc)

    def h(p: np.ndarray) -> float:
        if barrier == "distance":
            return float(distance_h(p, sc.obstacles, ctrl.inflate_by)[0].min())
        return float(superellipse_h(p, ctrl.centres, ctrl.axes, 10.0)[0].min())

    assume(h(state) >= 0)  # the guarantee is about safe states only
    u = ctrl.control(state, 0)
    assume(not ctrl.stats["fallbacks"])  # and about steps where the hard QP is feasible
    xn = step_np(state, u, sc.coef, sc.dt, sc.u_max)
    assert h(xn) >= -1e-9  # forward invariance of {h >= 0} in discrete time, drift included
    seg = path_clearance(np.stack([state, xn]), sc.obstacles).min()
    assert seg >= sc.body_radius
    if barrier == "distance":  # the whole swept segment keeps the full inflation
        assert seg >= ctrl.inflate_by - 1e-9
