"""Hand-over between S1 and S2 in the middle of a rollout (the MC's "interleave").

The paper's MC rejects a failed S1 rollout as a whole and has S2 solve the
query again from the start.  For a single-integrator robot the state is only a
position, so the verified part of a rejected rollout is a valid beginning of a
plan: S2 can take over where S1 went wrong, drive ``repair_steps`` steps, and
give control back to S1 (docs/dual.md).  This module holds the pieces that do
not depend on which systems are paired:

* ``RouteMonitor``: S1's online progress check, arc length along the guidance
  route (not distance to the goal, which detours such as wall gaps do not
  reduce), so a stuck S1 stops within ``window`` steps instead of running to
  its stall detector or horizon;
* ``handover_index`` / ``deadline_index``: where to cut a rejected S1 rollout
  (within its ``rollout.verified_prefix``; S2 then solves the
  ``rollout.residual_scenario`` from the cut).
"""
from __future__ import annotations

import math

import numpy as np

from ..routing import RouteProgress

DETOUR_REASON = "MC: projected eta_path"  # how a DetourMonitor's stop reason begins


class RouteMonitor:
    """``monitor(T, x)`` for ``NeuralPlanner.rollout``: a reason to stop when, over
    the last ``window`` steps (checked at every network query), neither the best
    arc length along the route grew nor the best distance to the goal shrank by
    ``gain`` metres.  Either counts as progress: the route measure sees a
    detour to a wall gap, the goal distance sees S1 going round an obstacle on
    the other side from the route."""

    def __init__(self, progress: RouteProgress, window: int = 40, gain: float = 0.3,
                 goal: np.ndarray | None = None) -> None:
        self.validate(window, gain)
        self.progress, self.window, self.gain = progress, int(window), float(gain)
        self.goal = np.asarray(progress.points[-1] if goal is None else goal, dtype=float)
        self.best = progress.s
        self.best_d = math.inf
        self._t: list[int] = [0]
        self._best: list[float] = [self.best]
        self._best_d: list[float] = [self.best_d]

    @staticmethod
    def validate(window: int, gain: float) -> None:
        if window < 1 or gain < 0:
            raise ValueError(f"progress window must be >= 1 step and gain >= 0 m, got {window}, {gain}")

    def __call__(self, T: int, x) -> str:
        self.best = max(self.best, self.progress.update(x))
        self.best_d = min(self.best_d, math.hypot(x[0] - self.goal[0], x[1] - self.goal[1]))
        self._t.append(int(T))
        self._best.append(self.best)
        self._best_d.append(self.best_d)
        if T < self.window:
            return ""
        # the bests at the last check at least `window` steps ago
        j = int(np.searchsorted(self._t, T - self.window, side="right")) - 1
        if self.best - self._best[j] < self.gain and self._best_d[j] - self.best_d < self.gain:
            return (f"MC: less than {self.gain:g} m of progress (along the guidance route or toward "
                    f"the goal) in {self.window} steps (at step {T})")
        return ""


class DeadlineMonitor:
    """``monitor(T, x)`` for S1's first attempt: a reason to stop once S2, covering
    ``pace`` m of route per step, would need more than ``share`` of the steps
    left to finish the rest of the guidance route from S1's best point so far.

    A policy that keeps moving without progressing (LSM's wandering) is
    stopped while S2 still has room to repair; one that progresses at a
    normal pace never triggers it on a route that fits the horizon.  A query
    whose route needs more than that share from the start is left alone (the
    rule would stop S1 before it moved)."""

    def __init__(self, progress: RouteProgress, horizon: int, pace: float, share: float) -> None:
        if not (pace > 0 and 0 < share <= 1):
            raise ValueError(f"deadline pace must be > 0 and share in (0, 1], got {pace}, {share}")
        self.progress, self.horizon, self.pace, self.share = progress, int(horizon), float(pace), float(share)
        self.length = progress.length
        self.best = progress.s
        self.off = (self.length - self.best) / self.pace > self.share * self.horizon

    def __call__(self, T: int, x) -> str:
        if self.off:
            return ""
        self.best = max(self.best, self.progress.update(x))
        need = (self.length - self.best) / self.pace
        if need > self.share * (self.horizon - T):
            return (f"MC: S2 would need {need:.0f} of the {self.horizon - T} steps left to finish the route "
                    f"(more than {self.share:g} of them, at {self.pace:g} m/step; at step {T})")
        return ""


class DetourMonitor:
    """``monitor(T, x)`` for S1's first attempt (ours, the quality-aware MC): a reason to
    stop once the trajectory's projected η_path, the route length over the length
    driven so far plus the rest of the route from S1's best point, falls below
    ``floor``.  A detour the route takes too advances the best point and costs
    nothing; wandering (driving without advancing along the route) is stopped while
    the cut at the best point can still drop it.  The length driven is summed over
    the monitor's calls (every network query), a slight underestimate."""

    def __init__(self, progress: RouteProgress, floor: float, start: np.ndarray) -> None:
        if not 0.0 < floor < 1.0:
            raise ValueError(f"path floor must be in (0, 1), got {floor}")
        self.progress, self.floor = progress, float(floor)
        self.length = progress.length
        self.best = progress.s
        self.driven = 0.0
        self.last = np.asarray(start, dtype=float).reshape(2).copy()

    def __call__(self, T: int, x) -> str:
        self.driven += math.hypot(x[0] - self.last[0], x[1] - self.last[1])
        self.last[0], self.last[1] = x[0], x[1]
        self.best = max(self.best, self.progress.update(x))
        total = self.driven + max(self.length - self.best, 0.0)
        if total > 0 and self.length / total < self.floor:
            return (f"{DETOUR_REASON} {self.length / total:.2f} < {self.floor:g} (driven {self.driven:.1f} m, "
                    f"{self.best:.1f} of the route's {self.length:.1f} m covered; at step {T})")
        return ""


def handover_index(progress_along: np.ndarray, last_ok: int, backoff: int, tol: float = 0.05) -> int:
    """Where S2 takes over: the first state (within the verified prefix) that
    reached the best arc length, ``backoff`` steps earlier — so S2 starts
    before the manoeuvre that went wrong, not in it."""
    p = np.asarray(progress_along, dtype=float)[: last_ok + 1]
    if len(p) == 0:
        return 0
    k = int(np.flatnonzero(p >= p.max() - tol)[0])
    return max(0, k - int(backoff))


def deadline_index(progress_along: np.ndarray, k: int, route_length: float, steps_left: int,
                   pace: float) -> int:
    """The latest cut j <= k from which S2, covering ``pace`` metres of route per
    step, can still finish the route (``route_length`` - s_j metres) within the
    ``steps_left`` - j steps the query has left; 0 when no such cut exists.

    An S1 piece that ran out the horizon (a slow or wandering S1) would
    otherwise be cut near its end, where no solver can reach the goal in the
    steps that remain, and the MC would pay for a fresh S2 solve."""
    p = np.asarray(progress_along, dtype=float)[: int(k) + 1]
    j = np.arange(len(p))
    ok = np.flatnonzero(route_length - p <= pace * (int(steps_left) - j))
    return int(ok[-1]) if len(ok) else 0
