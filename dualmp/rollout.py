"""The core record every planner returns, the guarded call that never raises, and
where a rejected rollout may be resumed.

Lives below ``planners/`` and ``learning/`` (both use it; it uses neither), so
that the batch layer, DAgger and the metacognitive controller share one
definition of "what a planning call returns", "how a failing call is turned
into a failure record with its reason", and "how much of a rejected rollout is
a valid beginning of a plan" (``verified_prefix``; ``residual_scenario``: the
same query from a new start, with the guidance route seeded from the original
one, since routing on LSM costs ~50 ms per query).
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field, replace
import math
import signal
import threading
import time
import traceback
from typing import Any, Iterator, Protocol

import numpy as np

from .geometry import in_bounds, segment_rect_distance
from .metrics import verify
from .routing import Route
from .scenario import Scenario

STATUSES = ("reached", "collided", "timeout", "stalled", "infeasible", "error")
HARD_GRACE_S = 5.0  # the SIGALRM backstop fires this long after the cooperative budget


@dataclass
class Rollout:
    """An executed trajectory and how it ended.

    ``outcome`` is set by composite planners (the metacognitive controller puts
    its typed ``DualOutcome`` there: which system solved it, the S1/S2 times);
    single-system planners leave it None.
    """

    states: np.ndarray  # (T+1, 2)
    controls: np.ndarray  # (T, 2)
    status: str
    solver: str
    wall_time_s: float = 0.0
    stats: dict = field(default_factory=dict)
    error: str = ""
    source: str = "S2"  # "S1" or "S2": which system produced the trajectory
    confidence: float = 1.0
    outcome: Any = None
    # CPU seconds of this process while planning (solve_one): unlike the wall time it does
    # not grow when other work shares the machine, so ratios between configurations stay
    # comparable on a loaded machine (NaN where not measured)
    cpu_time_s: float = math.nan

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"unknown rollout status {self.status!r}")
        self.states = np.asarray(self.states, dtype=float).reshape(-1, 2)
        self.controls = np.asarray(self.controls, dtype=float).reshape(-1, 2)

    @property
    def steps(self) -> int:
        return len(self.controls)


class Planner(Protocol):
    name: str

    def plan(self, scenario: Scenario, budget_s: float = 60.0, warm_start: np.ndarray | None = None) -> Rollout:
        ...


class RouteTracker(Protocol):
    """Arc length along a route (``planners.handover.RouteProgress``): what
    ``residual_scenario`` reads to seed the rest of the route."""

    points: np.ndarray  # (N, 2) route vertices
    cum: np.ndarray  # (N,) arc length at each vertex

    def point(self, s: float) -> np.ndarray:
        ...


class InfeasibleStep(RuntimeError):
    """The controller found no admissible control at this state."""


class PlanTimeout(Exception):
    pass


@contextmanager
def hard_timeout(seconds: float) -> Iterator[None]:
    """Raise PlanTimeout in the main thread after `seconds` (no-op off the main thread)."""
    if seconds <= 0 or not math.isfinite(seconds) or threading.current_thread() is not threading.main_thread():
        yield
        return

    def _raise(signum, frame):
        raise PlanTimeout(f"hard wall-clock limit of {seconds:g} s hit inside the solver")

    old = signal.signal(signal.SIGALRM, _raise)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def failure_rollout(sc: Scenario, planner: str, status: str, error: str, wall: float) -> Rollout:
    """The robot standing at the start, with the reason it never moved."""
    return Rollout(sc.start[None], np.zeros((0, 2)), status, planner, wall, {}, error)


def solve_one(planner, sc: Scenario, budget_s: float) -> Rollout:
    """Plan one instance; every failure becomes a Rollout with status and reason (one
    without a collision-free path for the disc at once, `routing.path_problem`).  The
    rollout carries the process's CPU time of the call (``cpu_time_s``) beside its wall time."""
    c0 = time.process_time()
    ro = _solve_one(planner, sc, budget_s)
    ro.cpu_time_s = time.process_time() - c0
    return ro


def _solve_one(planner, sc: Scenario, budget_s: float) -> Rollout:
    """solve_one without the CPU clock."""
    t0 = time.perf_counter()
    name = getattr(planner, "name", type(planner).__name__)
    if not math.isfinite(sc.ref_length):  # no reference length recorded: is there a path at all?
        from .routing import path_problem

        why = path_problem(sc)
        if why:  # not worth the budget: the instance fails at once, with the reason
            return failure_rollout(sc, name, "infeasible", f"unsolvable: {why}", time.perf_counter() - t0)
    try:
        with hard_timeout(budget_s + HARD_GRACE_S):
            ro = planner.plan(sc, budget_s=budget_s)
    except PlanTimeout as exc:
        return failure_rollout(sc, name, "timeout", str(exc), time.perf_counter() - t0)
    except Exception as exc:  # one bad instance must not stop the batch
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return failure_rollout(sc, name, "error", tb, time.perf_counter() - t0)
    if not isinstance(ro, Rollout):
        return failure_rollout(sc, name, "error", f"planner returned {type(ro).__name__}, not a Rollout",
                               time.perf_counter() - t0)
    return ro


def verified_prefix(sc: Scenario, states: np.ndarray) -> int:
    """Index of the last state up to which every segment keeps the disc clear
    and inside the workspace: the strict verifier's first failing segment."""
    s = np.asarray(states, dtype=float).reshape(-1, 2)
    first = verify(sc, s).first_collision
    return first if first >= 0 else len(s) - 1


def residual_scenario(sc: Scenario, start: np.ndarray, horizon: int, progress: RouteTracker | None = None,
                      s_at: float | None = None, route: Route | None = None,
                      key_clearance: float | None = None) -> Scenario:
    """The query from ``start`` with ``horizon`` steps left.  With the original
    guidance ``route`` (asked for at ``key_clearance``; ``progress`` tracks it,
    ``s_at`` = the start's arc length), the rest of that route is seeded as the
    new query's guidance route when the joining segment keeps the route's own
    clearance, so S2 does not search again."""
    sub = replace(sc, start=np.asarray(start, dtype=float).copy(), horizon=int(horizon), _cache={},
                  difficulty=math.nan, ref_length=math.nan)
    if progress is None or s_at is None or route is None or key_clearance is None:
        return sub
    clearance = float(route.clearance)
    x = sub.start
    cum = progress.cum
    rest = progress.points[cum > s_at + 1e-9]
    join = progress.point(s_at)
    pts = np.vstack([x[None], join[None], rest]) if np.linalg.norm(join - x) > 1e-9 else np.vstack([x[None], rest])
    if len(pts) < 2:
        return sub
    if len(sc.obstacles):
        seg = segment_rect_distance(pts[:-1], pts[1:], sc.obstacles).min(axis=1)
        if seg.min() < clearance - 1e-9:  # the join is not clear at the route's clearance
            return sub
    if not in_bounds(pts, sc.bounds).all():
        return sub
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    sub._cache[f"guidance_route_{key_clearance:.4f}"] = Route(pts, length, clearance)
    return sub
