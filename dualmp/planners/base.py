"""The shared closed loop of the feedback planners.

Every planner (S1, S2 or Dual) returns a ``Rollout`` (``dualmp.rollout``,
re-exported here).  Feedback planners (CBF,
MPC, the neural policy) implement a per-step `Controller`; `run_closed_loop`
executes it under the true dynamics so that all of them stop, time out and
report status the same way.
"""
from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Protocol

import numpy as np

from ..dynamics import step_np
from ..geometry import in_bounds, min_signed_distance, path_clearance
from ..rollout import STATUSES, InfeasibleStep, Planner, Rollout  # noqa: F401  (re-exported)
from ..scenario import Scenario


class Controller(Protocol):
    """A feedback law queried once per step by the closed loop."""

    def reset(self, scenario: Scenario, warm_start: np.ndarray | None = None) -> None:
        ...

    def control(self, state: np.ndarray, t: int) -> np.ndarray:
        """The control to apply at step t; may raise InfeasibleStep."""
        ...


@dataclass
class LoopSettings:
    stall_window: int = 160  # steps (12 s) ...
    stall_distance: float = 0.15  # ... within which the robot must move this far
    check_collisions: bool = True


def _segment_unsafe(x: np.ndarray, xn: np.ndarray, rects: np.ndarray, r: float, bounds) -> bool:
    """Exact swept-disc test of one step, pre-screened: a segment whose start is
    farther than r + its length from every rectangle cannot touch one."""
    if not in_bounds(xn, bounds)[0]:
        return True
    if len(rects) == 0:
        return False
    if min_signed_distance(x[None], rects)[0] >= r + float(np.linalg.norm(xn - x)):
        return False
    return bool(path_clearance(np.stack([x, xn]), rects).min() < r)


def run_closed_loop(
    controller: Controller,
    scenario: Scenario,
    budget_s: float,
    solver: str,
    warm_start: np.ndarray | None = None,
    settings: LoopSettings | None = None,
) -> Rollout:
    """Execute `controller` under the true dynamics until goal, collision, stall,
    horizon or wall-clock budget; never raises for a controller failure."""
    st = settings or LoopSettings()
    t0 = time.perf_counter()
    xs = [scenario.start.copy()]
    us: list[np.ndarray] = []
    status, err = "timeout", f"horizon of {scenario.horizon} steps exhausted"
    coef, rects, r = scenario.coef, scenario.obstacles, scenario.body_radius
    try:
        controller.reset(scenario, warm_start)
        x = xs[0]
        for t in range(scenario.horizon):
            if np.linalg.norm(x - scenario.goal) <= scenario.goal_tol:
                status, err = "reached", ""
                break
            if time.perf_counter() - t0 > budget_s:
                status, err = "timeout", f"wall-clock budget of {budget_s:g} s exceeded at step {t}"
                break
            u = np.clip(np.asarray(controller.control(x, t), dtype=float).reshape(2), -scenario.u_max, scenario.u_max)
            if not np.all(np.isfinite(u)):
                raise InfeasibleStep(f"non-finite control at step {t}")
            xn = step_np(x, u, coef, scenario.dt, scenario.u_max)
            us.append(u)
            xs.append(xn)
            if st.check_collisions and _segment_unsafe(x, xn, rects, r, scenario.bounds):
                status, err = "collided", f"swept disc hits an obstacle or leaves the workspace at step {t}"
                x = xn
                break
            x = xn
            if t + 1 >= st.stall_window:
                back = xs[-st.stall_window - 1]
                if np.linalg.norm(x - back) < st.stall_distance:
                    status, err = "stalled", f"moved less than {st.stall_distance} m in {st.stall_window} steps"
                    break
        else:
            if np.linalg.norm(x - scenario.goal) <= scenario.goal_tol:
                status, err = "reached", ""
    except InfeasibleStep as exc:
        status, err = "infeasible", str(exc)
    except Exception as exc:  # a solver bug on one instance must not stop the batch
        status, err = "error", f"{exc.__class__.__name__}: {exc}"
    wall = time.perf_counter() - t0
    stats = dict(getattr(controller, "stats", {}) or {})
    return Rollout(np.array(xs), np.array(us).reshape(-1, 2), status, solver, wall, stats, err)
