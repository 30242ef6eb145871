"""The core record every planner returns, and the guarded call that never raises.

Lives below ``planners/`` and ``learning/`` (both use it; it uses neither), so
that the batch layer, DAgger and the metacognitive controller share one
definition of "what a planning call returns" and "how a failing call is
turned into a failure record with its reason".
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field
import math
import signal
import threading
import time
import traceback
from typing import Any, Iterator, Protocol

import numpy as np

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
