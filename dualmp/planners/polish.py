"""S2 polish of a verified trajectory (ours; the quality-aware MC, docs/dual.md).

A verified S1 rollout can be a poor trajectory: the one-step safety filter
lets the disc skim obstacles, and η_clear (the smallest gap over the whole
trajectory) is then near 0 whatever the rest looks like.  Solving the query
again with S2 would fix it at S2's full price.  The polish instead hands S2
only the *stretches* where the trajectory passes closer than a target gap:

1. ``low_clearance_stretches``: the runs of segments whose disc gap is below
   the target (runs closer than ``merge`` steps are one stretch);
2. per stretch, S2 takes over ``lead`` steps before it and **tracks the S1
   trajectory itself**, time-indexed (MPC: the S1 states are its reference
   points and its first solve's initial guess; CBF: the nominal control steers
   to the next S1 state and the barrier keeps its margin), so S2's own
   clearance terms push the path off the obstacle while it follows S1's route;
3. once past the stretch, S2 rejoins S1's trajectory with one step to an S1
   state within reach of the box-bounded control (the one whose required control
   is closest to S1's own there), and S1's states go on unchanged: the state is
   only a position, so S1's tail is still an executable continuation.

The composite is accepted by the caller only if it passes the strict check and
scores higher than the S1 rollout; a stretch S2 cannot rejoin from within
``extra`` steps, a failed S2 step, or more than ``max_steps`` S2 steps in all
make the polish fail, and the S1 rollout stands.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import math
import time
from typing import Any

import numpy as np

from ..dynamics import drift_np, step_np
from ..geometry import in_bounds, path_clearance, segments_clear_of_rects
from ..rollout import InfeasibleStep, Rollout
from ..routing import Route, arc_lengths
from ..scenario import Scenario
from .cbf import CBFController, CBFPlanner
from .mpc import MPCController, MPCPlanner


# ---------------------------------------------------------------- where to polish
def low_clearance_stretches(sc: Scenario, states: np.ndarray, gap: float, merge: int = 10) -> list[tuple[int, int]]:
    """Runs [a, b] of segment indices (segment i joins states i and i+1) whose disc
    gap is below ``gap``; runs separated by fewer than ``merge`` segments are merged."""
    s = np.asarray(states, dtype=float).reshape(-1, 2)
    if len(sc.obstacles) == 0 or len(s) < 2:
        return []
    bad = np.flatnonzero(path_clearance(s, sc.obstacles) - sc.body_radius < gap)
    runs: list[list[int]] = []
    for i in bad.tolist():
        if runs and i - runs[-1][1] <= merge:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    return [(a, b) for a, b in runs]


# ---------------------------------------------------------------- trackers
class MPCTracker(MPCController):
    """The MPC with time-indexed references: the given trajectory's states from the
    current step on (padded with its last), instead of points along the guidance route."""

    def track(self, ref: np.ndarray, k0: int, u_prev: np.ndarray) -> None:
        """Follow ``ref`` (states), starting at its index ``k0``; call after reset."""
        self.ref, self.k0 = np.asarray(ref, dtype=float), int(k0)
        self.u_prev = np.asarray(u_prev, dtype=float).reshape(2).copy()

    def _references(self, x: np.ndarray, t: int) -> np.ndarray:
        self._cold = False
        idx = np.minimum(self.k0 + t + 1 + np.arange(self.settings.horizon), len(self.ref) - 1)
        return self.ref[idx]


class CBFTracker(CBFController):
    """The CBF-QP with a nominal control that steers to the given trajectory's next
    state (drift compensated, clipped to the box); the barrier rows are the CBF's own."""

    def track(self, ref: np.ndarray, k0: int, u_prev: np.ndarray | None = None) -> None:
        self.ref, self.k0, self._t = np.asarray(ref, dtype=float), int(k0), 0

    def control(self, state: np.ndarray, t: int) -> np.ndarray:
        self._t = t
        return super().control(state, t)

    def nominal(self, x: np.ndarray, f: np.ndarray) -> np.ndarray:
        target = self.ref[min(self.k0 + self._t + 1, len(self.ref) - 1)]
        return np.clip((target - x) / self.dt - f, -self.umax, self.umax)


def tracking_controller(s2: Any):
    """A tracker of the same S2 (its solver and settings; the MPC's NLP is shared
    through the process cache), or ``s2.tracking_controller()`` if it offers one;
    None when there is none (the polish is then unavailable)."""
    own = getattr(s2, "tracking_controller", None)
    if callable(own):
        return own()
    if isinstance(s2, MPCPlanner):
        return MPCTracker(s2.solver, s2.settings)
    if isinstance(s2, CBFPlanner):
        return CBFTracker(s2.settings)
    return None


# ---------------------------------------------------------------- the polish
@dataclass(frozen=True)
class PolishSettings:
    gap: float = 0.2  # m: stretches with a smaller disc gap are polished
    lead: int = 5  # S2 takes over this many steps before a stretch
    extra: int = 30  # ... and must rejoin within this many steps after it
    merge: int = 10  # stretches closer than this are one
    max_steps: int = 200  # S2 steps in all; more and the polish is not tried / fails
    reach: int = 6  # the rejoin may skip or repeat up to this many S1 steps


@dataclass
class PolishResult:
    rollout: Rollout | None  # the composite (None: nothing to polish, or failed)
    s2_time_s: float
    s2_steps: int
    stretches: int
    note: str


def _residual(sc: Scenario, states: np.ndarray, k: int, tag_clearance: float, cbf_clearance: float) -> Scenario:
    """The query from S1's state k with the rest of S1's path seeded as the guidance
    route (both keys S2 reads), so S2's reset does not search a route it will not use."""
    pts = np.asarray(states[k:], dtype=float)
    if len(pts) < 2:
        pts = np.vstack([pts, pts])
    sub = replace(sc, start=pts[0].copy(), horizon=int(sc.horizon) - k, _cache={}, difficulty=math.nan,
                  ref_length=math.nan)
    route = Route(pts, float(arc_lengths(pts)[-1]), float(tag_clearance))
    sub._cache[f"guidance_route_{tag_clearance:.4f}"] = route
    sub._cache[f"cbf_route_{cbf_clearance:.4f}"] = (pts, float(cbf_clearance))
    return sub


def _join(sc: Scenario, x: np.ndarray, states: np.ndarray, controls: np.ndarray, lo: int, hi: int):
    """The S1 index j in [lo, hi] to step to from x in one box-bounded control whose
    segment keeps the disc clear (exact) and in the workspace: the one whose required
    control is closest to S1's own control into state j.  None when there is none."""
    hi = min(hi, len(states) - 1)
    if hi < lo:
        return None
    js = np.arange(lo, hi + 1)
    f = drift_np(x[None], sc.coef)[0]
    u = (states[js] - x[None]) / sc.dt - f[None]
    ok = np.all(np.abs(u) <= sc.u_max * (1 + 1e-12), axis=1)
    ok &= in_bounds(states[js], sc.bounds)
    if ok.any():
        ok[ok] = segments_clear_of_rects(np.repeat(x[None], int(ok.sum()), 0), states[js[ok]], sc.obstacles,
                                         sc.body_radius)
    if not ok.any():
        return None
    own = controls[np.clip(js - 1, 0, len(controls) - 1)]
    cost = np.where(ok, np.linalg.norm(u - own, axis=1) + 1e-3 * np.abs(js - lo), np.inf)
    i = int(np.argmin(cost))
    return int(js[i]), np.clip(u[i], -sc.u_max, sc.u_max)


def polish(sc: Scenario, rollout: Rollout, s2: Any, settings: PolishSettings, budget_s: float,
           route_clearance: float = 0.45) -> PolishResult:
    """Polish the low-clearance stretches of ``rollout`` with S2's tracker (module
    docstring).  The result is not verified here: the caller verifies and scores it."""
    t0 = time.perf_counter()
    S = settings
    xs1, us1 = np.asarray(rollout.states, dtype=float), np.asarray(rollout.controls, dtype=float)
    stretches = low_clearance_stretches(sc, xs1, S.gap, S.merge)
    if not stretches:
        return PolishResult(None, 0.0, 0, 0, "polish: no stretch below the target gap")
    need = sum(min(b + S.extra, len(us1)) - max(a - S.lead, 0) for a, b in stretches)
    if need > S.max_steps:
        return PolishResult(None, 0.0, 0, len(stretches),
                            f"polish: {len(stretches)} stretch(es) of ~{need} S2 steps > {S.max_steps}: not tried")
    ctrl = tracking_controller(s2)
    if ctrl is None:
        return PolishResult(None, 0.0, 0, len(stretches), "polish: S2 offers no tracking controller")
    cbf_clear = float(getattr(getattr(s2, "settings", None), "route_clearance", route_clearance))
    xs: list[np.ndarray] = [xs1[:1]]
    us: list[np.ndarray] = []
    pos, s2_steps = 0, 0  # the composite so far ends at S1's state `pos`
    for a, b in stretches:
        k = max(a - S.lead, pos)
        xs.append(xs1[pos + 1:k + 1])
        us.append(us1[pos:k])
        sub = _residual(sc, xs1, k, route_clearance, cbf_clear)
        try:
            ctrl.reset(sub, (xs1[k:], us1[k:]))
            ctrl.track(xs1, k, us1[k - 1] if k > 0 else np.zeros(2))
        except Exception as exc:
            return PolishResult(None, time.perf_counter() - t0, s2_steps, len(stretches),
                                f"polish: S2 tracker reset failed ({exc.__class__.__name__}: {exc})")
        x, joined = xs1[k].copy(), None
        px, pu = [], []
        for t in range(b + 1 + S.extra - k):
            if time.perf_counter() - t0 > budget_s:
                return PolishResult(None, time.perf_counter() - t0, s2_steps, len(stretches), "polish: budget")
            try:
                u = np.clip(np.asarray(ctrl.control(x, t), dtype=float).reshape(2), -sc.u_max, sc.u_max)
            except (InfeasibleStep, Exception) as exc:
                return PolishResult(None, time.perf_counter() - t0, s2_steps, len(stretches),
                                    f"polish: S2 step failed ({exc.__class__.__name__}: {exc})")
            xn = step_np(x, u, sc.coef, sc.dt, sc.u_max)
            s2_steps += 1
            if not (np.all(np.isfinite(xn)) and in_bounds(xn[None], sc.bounds)[0]
                    and segments_clear_of_rects(x[None], xn[None], sc.obstacles, sc.body_radius)[0]):
                return PolishResult(None, time.perf_counter() - t0, s2_steps, len(stretches),
                                    f"polish: S2's step {t} from S1 state {k} is not clear")
            px.append(xn)
            pu.append(u)
            x = xn
            if np.linalg.norm(x - sc.goal) <= sc.goal_tol:  # S2 landed on its own
                joined = (len(xs1) - 1, None)
                break
            j = k + t + 1  # the S1 index S2 is level with in time
            if j > b:  # past the stretch: step back onto S1's trajectory if one step reaches it
                hit = _join(sc, x, xs1, us1, max(b + 1, j + 1 - S.reach), j + 1 + S.reach)
                if hit is not None:
                    joined = hit
                    break
        if joined is None:
            return PolishResult(None, time.perf_counter() - t0, s2_steps, len(stretches),
                                f"polish: S2 did not rejoin S1's trajectory within {S.extra} steps of stretch "
                                f"[{a}, {b}]")
        xs.append(np.array(px))
        us.append(np.array(pu))
        j, uj = joined
        if uj is None:  # reached the goal: the composite ends here
            pos = None
            break
        xs.append(xs1[j:j + 1])
        us.append(uj[None])
        pos = j
    if pos is not None:
        xs.append(xs1[pos + 1:])
        us.append(us1[pos:])
    S_ = np.concatenate([v.reshape(-1, 2) for v in xs])
    U_ = np.concatenate([v.reshape(-1, 2) for v in us]) if us else np.zeros((0, 2))
    ro = Rollout(S_, U_, "reached" if np.linalg.norm(S_[-1] - sc.goal) <= sc.goal_tol else rollout.status,
                 f"{rollout.solver}+polish", time.perf_counter() - t0, {"polish_s2_steps": s2_steps},
                 "", source=rollout.source, confidence=rollout.confidence)
    return PolishResult(ro, time.perf_counter() - t0, s2_steps, len(stretches),
                        f"polish: {len(stretches)} stretch(es), {s2_steps} S2 steps")
