"""System-1: the learned policy rolled out under the true dynamics (planner "NN").

Per step: every ``hold`` steps the network proposes a control (previous
control + Δu, features from ``learning.features.compute_features``) that is
held; each step the one-step safety filter passes the proposal or replaces it.

Safety filter (paper §Neural S1, docs/spec.md §S1 safety filter): candidates in tiers

    1. the proposal
    2. the proposal rotated by ±15°, ±30°, …, ±90°
    3. the proposal scaled by 0.6 and 0.3
    4. the proposal rotated by ±105°, …, ±165°, 180°
    5. the goal-directed control (drift-compensating, obstacle-ignoring)
    6. zero
    7. (ours, ``escape=True``) full-authority controls in 16 directions

each clipped to the control box.  A candidate is admissible when its next
segment keeps the robot disc clear of every rectangle (exact segment–rectangle
distance at least r_body + 1e-9; a 1-Lipschitz bound clears far rectangles, the exact
test runs on the near ones) and its end state lies in the workspace.  The
first non-empty tier wins; within it the candidate closest to the proposal,
ties broken by the distance to the goal after the step.  When no candidate is
admissible the rollout stops ("infeasible").  The whole rollout is verified
again at the end with ``geometry.segments_clear_of_rects`` (every segment, exact).

Tier 7 is our addition: the paper's tiers rotate and scale the *proposal*, so
a slow proposal near a wall under strong drift leaves no admissible candidate
although a full-authority control would escape.  It is reached only when
tiers 1–6 are all inadmissible, so it changes nothing else (docs/s1.md has
the effect per family); ``escape=False`` gives the paper's filter.

Terminal capture (ours, ``capture_radius`` > 0, on in config/config.yaml): at a query
step within ``capture_radius`` of the goal whose straight segment to the goal
is clear for the disc, the proposal is the drift-compensating goal-directed
control (recomputed every step, still filtered) instead of the network's. The
trained policies tend to orbit the goal: within 2 m they spend 11–42 % of
their steps, and most failures that come that close never land
(docs/s1.md).

Comfort preference (ours, ``comfort_margin`` > 0, off by default): the filter
first looks for a step that keeps a band of that much disc gap (or, inside
the band, does not go deeper), over all its tiers, and only when none does
decides with the hard test as above; suspended after ``comfort_patience``
steps without progress toward the goal (``SafetyFilter.choose_comfortable``,
docs/s1.md).

Early stops (besides goal, horizon and budget): "stalled" when the robot moved
less than 0.15 m in 160 steps (as ``run_closed_loop``) and, only with
``progress_window=W`` (off by default, as in the paper), when it did not get
``progress_distance`` (0.25 m) closer to the goal than its best within W
steps.  W = 240 roughly halves the time spent on failing rollouts (an S1 that
fails fast hands over to S2 sooner) but also cuts rollouts that would have
succeeded after a long detour (docs/s1.md: −2 to −11 points of success).

Confidence = ½ (1 − fraction of steps where the filter replaced the proposal)
+ ½ progress, progress = clip(1 − |x_T − g| / |x_0 − g|, 0, 1) (1 when the
goal is reached): a rollout the filter had to steer constantly, or one that
stopped far from the goal, is one S1 should not be trusted on.
"""
from __future__ import annotations

import itertools
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..geometry import in_bounds, segments_clear_of_rects
from ..scenario import Scenario
from ..learning.checkpoint import read_checkpoint
from ..learning.features import (NOMINAL_GAIN, compute_features, goal_directed_control, situation_grid,
                                  static_dynamics, WindowFeatures)
from ..learning.numpy_policy import NumpyPolicy
from ..learning.subgoal import SubgoalTracker
from ..native import point_dist_list as _point_dist_list, search_batch, step_check
from .base import LoopSettings, Rollout
from .s1_options import S1Options

if TYPE_CHECKING:  # run-time S1 never imports torch
    from ..learning.model import S1Policy

CLEARANCE_EPS = 1e-9
REJECT_MARGIN = 1e-7  # m: segment_hits' box pre-test; ≫ the test's rounding errors (~1e-14 m)
H_NEVER = 10**9  # a window longer than any horizon: the rule is off
_TOKENS = itertools.count()


def segment_hits(ax: float, ay: float, bx: float, by: float, rect, r: float) -> bool:
    """True unless the segment a–b keeps a distance > r from the rectangle (scalar maths).

    The segment comes within r of the box exactly when it meets the box grown by r
    (the union of the box widened in x, the box heightened in y and four corner
    discs); the closed sets make the test conservative at distance exactly r.

    Two pre-tests give the same answer as the full test, cheaper (the float operations
    below are accurate to a few ulps, ~1e-14 m at workspace scale, ≪ REJECT_MARGIN):
    end points both more than r + REJECT_MARGIN beyond one side of the box: False
    (a Liang–Barsky bound leaves t0 > t1, every corner's closest point stays > r away);
    end point b more than REJECT_MARGIN inside the widened or the heightened box: True
    (t = 1 satisfies every Liang–Barsky bound with room, so t0 <= t1).  Most calls
    (the filter's rotated candidates that run into a wall) end here.  Callers that have
    b's point distance d(b) (``point_dist_list``'s operations) answer True without the
    call when d(b) < r − REJECT_MARGIN: b itself lies within r of the box, and that test
    (which the second pre-test is a case of) covers b near a corner too.
    """
    x1, y1, x2, y2 = rect
    m = r + REJECT_MARGIN
    if ((ax < x1 - m and bx < x1 - m) or (ax > x2 + m and bx > x2 + m)
            or (ay < y1 - m and by < y1 - m) or (ay > y2 + m and by > y2 + m)):
        return False
    m, e = r - REJECT_MARGIN, REJECT_MARGIN
    if ((x1 - m < bx < x2 + m and y1 + e < by < y2 - e)
            or (x1 + e < bx < x2 - e and y1 - m < by < y2 + m)):
        return True
    return _segment_hits_full(ax, ay, bx, by, rect, r)


def _segment_hits_full(ax: float, ay: float, bx: float, by: float, rect, r: float) -> bool:
    """``segment_hits`` without its pre-tests (Liang–Barsky on the two grown boxes, then the corner discs)."""
    x1, y1, x2, y2 = rect
    dx, dy = bx - ax, by - ay
    for lo_x, lo_y, hi_x, hi_y in ((x1 - r, y1, x2 + r, y2), (x1, y1 - r, x2, y2 + r)):
        t0, t1, hit = 0.0, 1.0, True
        for p, q in ((-dx, ax - lo_x), (dx, hi_x - ax), (-dy, ay - lo_y), (dy, hi_y - ay)):
            if p == 0.0:
                if q < 0.0:
                    hit = False
                    break
            else:
                t = q / p
                if p < 0.0:
                    t0 = max(t0, t)
                else:
                    t1 = min(t1, t)
                if t0 > t1:
                    hit = False
                    break
        if hit:
            return True
    L2 = dx * dx + dy * dy
    r2 = r * r
    for cx, cy in ((x1, y1), (x2, y1), (x2, y2), (x1, y2)):
        t = 0.0 if L2 == 0.0 else min(1.0, max(0.0, ((cx - ax) * dx + (cy - ay) * dy) / L2))
        ex, ey = ax + t * dx - cx, ay + t * dy - cy
        if ex * ex + ey * ey <= r2:
            return True
    return False


def _tier_angles() -> list[list[float]]:
    small = [s * a for a in range(15, 91, 15) for s in (1, -1)]
    large = [s * a for a in range(105, 180, 15) for s in (1, -1)] + [180]
    return [small, large]


class SafetyFilter:
    """The one-step tiered filter for one scenario (vectorised candidate checks)."""

    def __init__(self, scenario: Scenario, escape: bool = True, comfort: float = 0.0) -> None:
        """``comfort``: ``S1Options.comfort_margin`` (>= 0, checked there)."""
        self.sc = scenario
        self.comfort = float(comfort)  # (ours) preferred extra gap, see choose_comfortable
        self.rects = scenario.obstacles
        r = self.rects
        self.c = 0.5 * (r[:, :2] + r[:, 2:])
        self.h = 0.5 * (r[:, 2:] - r[:, :2])
        self.need = scenario.body_radius + CLEARANCE_EPS
        self.rect_list = [tuple(float(v) for v in q) for q in r]
        self.ch_list = [tuple(float(v) for v in q) for q in np.concatenate([self.c, self.h], 1)]
        self.bounds = tuple(float(v) for v in scenario.bounds)
        self.coef = scenario.coef
        small, large = _tier_angles()
        def rot(angles: list[float]) -> np.ndarray:
            a = np.radians(np.asarray(angles, dtype=float))
            return np.stack([np.stack([np.cos(a), -np.sin(a)], -1), np.stack([np.sin(a), np.cos(a)], -1)], -2)

        self.rot_small, self.rot_large = rot(small), rot(large)
        self.rot_both = np.concatenate([self.rot_small, self.rot_large])
        self._early_sizes = [len(small), 2, len(large)]
        a = np.radians(np.arange(0.0, 360.0, 22.5))
        um = scenario.u_max
        self.escape = np.clip(um * math.sqrt(2.0) * np.stack([np.cos(a), np.sin(a)], 1), -um, um) if escape else None
        self.goal_xy = (float(scenario.goal[0]), float(scenario.goal[1]))
        self._tiers_key: tuple[float, float] | None = None  # the proposal _tiers_u was built for
        self._late: tuple | None = None  # tiers 5-6, built on first use
        self._coef_list = [float(v) for v in scenario.coef]
        self._goal_arr = (np.float64(scenario.goal[0]), np.float64(scenario.goal[1]))
        self._u_bounds = (-scenario.u_max, scenario.u_max)
        self._tiers_u: tuple = ()
        # the rectangles as contiguous float64 (M, 4) for search_batch: (cx, cy, hx, hy), (x1, y1, x2, y2)
        self._ch = np.ascontiguousarray(np.concatenate([self.c, self.h], 1), dtype=float).reshape(-1, 4)
        self._rects_c = np.ascontiguousarray(r, dtype=float).reshape(-1, 4)

    def point_dist(self, p: np.ndarray) -> np.ndarray:
        """Unsigned distance (K, M) from points (K, 2) to each rectangle (0 inside)."""
        q = np.abs(p[:, None, :] - self.c[None]) - self.h[None]
        return np.sqrt(np.square(np.maximum(q, 0.0)).sum(-1))

    def point_dist_list(self, px: float, py: float) -> list[float]:
        """``point_dist`` of one point as a list (compiled scalar maths, the same IEEE
        operations: bit-identical, and several times faster than numpy for ≤ 40 rectangles)."""
        return _point_dist_list(px, py, self._ch)

    def admissible(self, x: np.ndarray, xn: np.ndarray, dx: np.ndarray | None = None,
                   need: float | None = None) -> np.ndarray:
        """(K,) boolean for segments x → xn[k]: end state in the workspace and exact
        distance at least ``need`` (default r_body + 1e-9) from every rectangle;
        dx = point_dist(x[None]) if known."""
        need = self.need if need is None else float(need)
        xmin, xmax, ymin, ymax = self.bounds  # geometry.in_bounds, inlined
        px, py = xn[:, 0], xn[:, 1]
        ok = (px >= xmin) & (px <= xmax) & (py >= ymin) & (py <= ymax)
        if len(self.rects) == 0:
            return ok
        da = self.point_dist(x[None]) if dx is None else dx
        db = self.point_dist(xn)
        dv = xn - x[None]
        L = np.sqrt(np.square(dv).sum(axis=1))  # = np.linalg.norm(dv, axis=1), without its dispatch
        # 1-Lipschitz bound: dist(segment, R) >= (d(a) + d(b) - L) / 2
        close = ((da + db - L[:, None]) * 0.5 < need) & ok[:, None]  # (K, M): pairs needing the exact test
        ks, ms = np.nonzero(close)
        if len(ks) <= 16:  # a few pairs: scalar tests (on lists: numpy item access is slow)
            rects, okl, xl = self.rect_list, ok.tolist(), xn.tolist()
            ax, ay = float(x[0]), float(x[1])
            for k, m in zip(ks.tolist(), ms.tolist()):
                if okl[k] and segment_hits(ax, ay, xl[k][0], xl[k][1], rects[m], need):
                    okl[k] = False
            ok = np.array(okl)
        else:
            k = np.flatnonzero(close.any(axis=1))
            cols = np.flatnonzero(close[k].any(axis=0))
            # = segment_rect_distance(...).min(axis=1) >= need, exactly (geometry's far-pair pruning)
            ok[k] = segments_clear_of_rects(np.repeat(x[None], len(k), 0), xn[k], self.rects[cols], need)
        return ok

    def admissible_one(self, x0: float, x1: float, n0: float, n1: float, da: list[float]) -> bool:
        """``admissible(np.array([x0, x1]), np.array([[n0, n1]]), np.array([da]))[0]`` for one
        segment in scalar code (``da``: ``point_dist_list(x0, x1)``): the same IEEE operations,
        the same decision (more than 16 rectangles near the segment: ``admissible`` itself)."""
        xmin, xmax, ymin, ymax = self.bounds
        if not (n0 >= xmin and n0 <= xmax and n1 >= ymin and n1 <= ymax):
            return False
        if not self.rect_list:
            return True
        need, sqrt = self.need, math.sqrt
        ex, ey = n0 - x0, n1 - x1
        seg = sqrt(ex * ex + ey * ey)
        close = []
        for m, ((cx, cy, hx, hy), d) in enumerate(zip(self.ch_list, da)):
            qx, qy = abs(n0 - cx) - hx, abs(n1 - cy) - hy
            qx, qy = (qx if qx > 0.0 else 0.0), (qy if qy > 0.0 else 0.0)
            if (d + sqrt(qx * qx + qy * qy) - seg) * 0.5 < need:
                close.append(m)
        if len(close) > 16:
            return bool(self.admissible(np.array([x0, x1]), np.array([[n0, n1]]), np.array([da]))[0])
        rects = self.rect_list
        return not any(segment_hits(x0, x1, n0, n1, rects[m], need) for m in close)

    def _tier(self, i: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Tier i's candidate controls (unclipped)."""
        if i == 0:
            return u[None]
        if i == 1:
            return self.rot_small @ u
        if i == 2:
            return np.stack([0.6 * u, 0.3 * u])
        if i == 3:
            return self.rot_large @ u
        if i == 4:
            return goal_directed_control(x, self.sc.goal, self.coef, self.sc.u_max)[None]
        if i == 5:
            return np.zeros((1, 2))
        return self.escape

    @property
    def n_tiers(self) -> int:
        return 6 if self.escape is None else 7

    def candidates(self, x: np.ndarray, u: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Candidate controls per tier (the proposal first) and their closeness keys."""
        um = self.sc.u_max
        tiers = [np.clip(self._tier(i, x, u), -um, um) for i in range(self.n_tiers)]
        return tiers, [np.sqrt(np.square(t - u[None]).sum(axis=1)) for t in tiers]

    def choose(self, x: np.ndarray, u: np.ndarray, next_state, proposal_rejected: bool = False,
               dx: np.ndarray | None = None) -> np.ndarray | None:
        """The filtered control for proposal u: u itself when admissible, else the best
        of the first non-empty tier (None when no candidate is admissible).
        ``proposal_rejected``: the caller already found u (clipped) inadmissible with
        the same exact test, so tier 1 is not checked again; ``dx``: point_dist(x[None])
        (or its row as a list) when the caller has it."""
        return self._search(x, u, next_state, dx, None, not proposal_rejected)[1]

    def _early_tiers(self, u: np.ndarray) -> tuple[list, np.ndarray]:
        """Tiers 1–3 (rotations and scalings of u), clipped: their sizes and the candidates stacked.
        They depend on u alone, and a held proposal comes back step after step, so they
        are kept for the last u (the same expressions: the same values)."""
        key = (float(u[0]), float(u[1]))
        if self._tiers_key != key:
            um = self.sc.u_max
            rot = self.rot_both @ u  # tiers 1 and 3 in one product (each row as _tier's)
            k = len(self.rot_small)
            stacked = np.concatenate([rot[:k], np.stack([0.6 * u, 0.3 * u]), rot[k:]])
            self._tiers_key, self._tiers_u = key, (self._early_sizes, np.clip(stacked, -um, um, out=stacked))
        return self._tiers_u

    def _late_tiers(self, x: np.ndarray, u: np.ndarray) -> tuple[list, np.ndarray]:
        """Tiers 4 … n_tiers − 1 (goal-directed, zero, escape), clipped, as ``_early_tiers``.
        Tiers 5 and 6 are constants (np.clip leaves the escape controls as they are), kept
        with the filter; tier 4, ``goal_directed_control``, in scalar code with its operations
        (np.tanh / np.sin, np.clip as maximum then minimum: NaN passes)."""
        if self._late is None:
            um = self.sc.u_max
            rest = [np.clip(self._tier(i, x, u), -um, um) for i in range(5, self.n_tiers)]
            self._late = ([1] + [len(t) for t in rest], np.concatenate([np.zeros((1, 2))] + rest))
        sizes, stacked = self._late
        x0, x1 = float(x[0]), float(x[1])
        c0, c1, c2, c3, c4, c5 = self._coef_list
        gx, gy = self._goal_arr
        lo, hi = self._u_bounds
        tanh, sin = np.tanh, np.sin
        v0 = NOMINAL_GAIN * (gx - x0) - (-c0 * tanh(x0) + c2 * sin(x1) + c3 * x1)  # dynamics._field
        v1 = NOMINAL_GAIN * (gy - x1) - (-c1 * tanh(x1) + c4 * sin(x0) + c5 * x0)
        v0, v1 = (lo if v0 < lo else v0), (lo if v1 < lo else v1)
        v0, v1 = float(hi if v0 > hi else v0), float(hi if v1 > hi else v1)
        stacked = stacked.copy()
        stacked[0, 0], stacked[0, 1] = v0, v1
        return sizes, stacked

    def _search(self, x: np.ndarray, u: np.ndarray, next_state, dx: np.ndarray | None, comfort_need: float | None,
                with_u: bool) -> tuple[np.ndarray | None, np.ndarray | None]:
        """``_search_py``'s answer, its candidate tests run by the compiled ``search_batch``
        (``_filtercore.c``, the same operations in the same order: tested equal bit for bit);
        a NaN key (only NaN controls lead there) goes to ``_search_py`` itself."""
        x0, x1 = float(x[0]), float(x[1])
        da = self._dist_list(x0, x1, dx)
        u0, u1 = float(u[0]), float(u[1])
        gx, gy = self.goal_xy
        hard_best = None
        for sizes, stacked in self._batches(x, u, with_u):
            xn = np.ascontiguousarray(next_state(x, stacked), dtype=float)
            got = search_batch(x0, x1, u0, u1, gx, gy, stacked, xn, sizes, da, self._ch, self._rects_c,
                               self.bounds, self.need, comfort_need, hard_best is None)
            if got is None:
                return self._search_py(x, u, next_state, dx, comfort_need, with_u)
            b_c, b_h = got
            if hard_best is None and b_h >= 0:
                hard_best = stacked[b_h].copy()
                if comfort_need is None:
                    return None, hard_best
            if b_c >= 0:
                return stacked[b_c].copy(), hard_best
        return None, hard_best

    def _dist_list(self, x0: float, x1: float, dx) -> list[float]:
        """x's point distances as a list: ``dx`` (a list, or point_dist's row) when the caller has them."""
        if not len(self.rects):
            return []
        if dx is None:
            return self.point_dist_list(x0, x1)
        return dx if isinstance(dx, list) else np.asarray(dx).reshape(-1).tolist()

    def _batches(self, x: np.ndarray, u: np.ndarray, with_u: bool):
        """The two batches of candidates (the tiers' sizes, the candidates stacked): u itself
        when ``with_u`` and tiers 1-3 (``_early_tiers``), then the late tiers (built only if reached)."""
        sizes, stacked = self._early_tiers(u)
        if with_u:
            u_clip = np.clip(u[None], -self.sc.u_max, self.sc.u_max)
            sizes, stacked = [1] + sizes, np.concatenate([u_clip, stacked])
        yield sizes, stacked
        yield self._late_tiers(x, u)

    def _search_py(self, x: np.ndarray, u: np.ndarray, next_state, dx: np.ndarray | None, comfort_need: float | None,
                   with_u: bool) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The tiers in order (u itself first when ``with_u``): (the best candidate of the first
        tier with a comfortable one, the best of the first tier with an admissible one).
        Comfortable: admissible and the same test with distance ``comfort_need`` (None: no
        comfort test, and the search stops at the first admissible tier).  Best: the least
        key |c − u| + 1e-3·|x' − g|, the first on ties (np.argmin's choice).

        Each candidate is tested in scalar code, in the same IEEE operations as
        ``admissible`` (the end state from ``next_state`` on a batch of tiers, the Lipschitz
        bound (d(a) + d(b) − L)/2, ``segment_hits`` where the bound is below the distance),
        on the rectangles near x only: a segment of length <= L_max from x stays at least
        d(x, R) − L_max from R, so a rectangle with d(x, R) − L_max >= need + 1e-9 is clear
        for every candidate of the batch (the margin dwarfs rounding).  The answers are
        those of ``admissible``, which runs the exact test as ``segments_clear_of_rects``
        instead when more than 16 pairs need it: the two agree except on a distance within
        rounding (~1e-14 m) of the threshold."""
        x0, x1 = float(x[0]), float(x[1])
        u0, u1 = float(u[0]), float(u[1])
        gx, gy = self.goal_xy
        da = self._dist_list(x0, x1, dx)
        need = self.need
        top = need if comfort_need is None else max(need, comfort_need)
        need_in = need - REJECT_MARGIN
        comf_in = -math.inf if comfort_need is None else comfort_need - REJECT_MARGIN
        xmin, xmax, ymin, ymax = self.bounds
        ch, rects, sqrt = self.ch_list, self.rect_list, math.sqrt
        hard_best = None

        for sizes, stacked in self._batches(x, u, with_u):
            flat = stacked.tolist()
            ends = list(itertools.accumulate(sizes))
            tiers = [flat[e - n:e] for n, e in zip(sizes, ends)]
            xn = next_state(x, stacked)
            L = np.sqrt(np.square(xn - x[None]).sum(axis=1))  # as admissible
            l_max = float(L.max())
            near = [(d, ch[m], rects[m]) for m, d in enumerate(da) if d - l_max < top + 1e-9]
            xl, ll = xn.tolist(), L.tolist()
            j = 0
            for tier in tiers:
                # the tier's candidates in the workspace, by (key, position): the first that passes
                # a test is the least key, first on ties (the scan's choice), so the tests stop there
                cands = []
                for t0, t1 in tier:
                    (n0, n1), lk = xl[j], ll[j]
                    if xmin <= n0 <= xmax and ymin <= n1 <= ymax:
                        ex, ey, fx, fy = t0 - u0, t1 - u1, n0 - gx, n1 - gy
                        cands.append((sqrt(ex * ex + ey * ey) + 1e-3 * sqrt(fx * fx + fy * fy), j, t0, t1, n0, n1, lk))
                    j += 1
                if any(c[0] != c[0] for c in cands):  # a NaN key: the scan in order
                    b_c, b_h = self._scan_tier(cands, near, x0, x1, need, comfort_need)
                else:
                    cands.sort()
                    b_c = b_h = None
                    # the hard test decides a candidate only while the tier's (and the search's)
                    # first admissible one is open; after it, only a comfortable one counts
                    want_h = hard_best is None
                    for _, _, t0, t1, n0, n1, lk in cands:
                        hard = comf = True
                        for d_a, (cx, cy, hx, hy), rect in near:  # point_dist_list, inlined
                            qx, qy = abs(n0 - cx) - hx, abs(n1 - cy) - hy
                            qx, qy = (qx if qx > 0.0 else 0.0), (qy if qy > 0.0 else 0.0)
                            d_b = sqrt(qx * qx + qy * qy)
                            low = (d_a + d_b - lk) * 0.5
                            # an end point inside the distance (by REJECT_MARGIN): segment_hits' answer
                            if low < need and (d_b < need_in or segment_hits(x0, x1, n0, n1, rect, need)):
                                hard = comf = False
                                break
                            if (comf and comfort_need is not None and low < comfort_need
                                    and (d_b < comf_in or segment_hits(x0, x1, n0, n1, rect, comfort_need))):
                                comf = False
                                if not want_h:
                                    break
                        if not hard:
                            continue
                        if want_h:
                            b_h, want_h = (t0, t1), False
                            if comfort_need is None:
                                break
                        if comf and comfort_need is not None:
                            b_c = (t0, t1)
                            break
                if hard_best is None and b_h is not None:
                    hard_best = np.array(b_h)
                    if comfort_need is None:
                        return None, hard_best
                if b_c is not None:
                    return np.array(b_c), hard_best
        return None, hard_best

    @staticmethod
    def _scan_tier(cands: list, near: list, x0: float, x1: float, need: float,
                   comfort_need: float | None) -> tuple[tuple | None, tuple | None]:
        """One tier's (best comfortable, best admissible) candidate, every candidate tested in
        order (the least key, the first on ties; a NaN key as np.argmin's comparisons take it)."""
        sqrt = math.sqrt
        best_c = best_h = None
        key_c = key_h = math.inf
        for key, _, t0, t1, n0, n1, lk in cands:
            hard = comf = True
            for d_a, (cx, cy, hx, hy), rect in near:
                qx, qy = abs(n0 - cx) - hx, abs(n1 - cy) - hy
                qx, qy = (qx if qx > 0.0 else 0.0), (qy if qy > 0.0 else 0.0)
                low = (d_a + sqrt(qx * qx + qy * qy) - lk) * 0.5
                if low < need and segment_hits(x0, x1, n0, n1, rect, need):
                    hard = comf = False
                    break
                if (comf and comfort_need is not None and low < comfort_need
                        and segment_hits(x0, x1, n0, n1, rect, comfort_need)):
                    comf = False
            if not hard:
                continue
            if best_h is None or key < key_h:
                best_h, key_h = (t0, t1), key
            if comf and comfort_need is not None and (best_c is None or key < key_c):
                best_c, key_c = (t0, t1), key
        return best_c, best_h

    # ------------------------------------------------------------ comfort (ours)
    def comfort_need(self, dx) -> float:
        """The segment distance a *comfortable* step keeps from every rectangle:
        r_body + min(comfort, g0), g0 = the current disc gap (less 1e-6 m).  Outside
        the comfort band a step must not enter it; inside (a narrow gap, a start near
        a wall, drift) it must not get deeper, so a step along a wall or away from it
        is still comfortable.  ``dx``: the current point distances (list or array)."""
        if not len(self.rects):
            return self.need + self.comfort
        g0 = (min(dx) if isinstance(dx, list) else float(np.min(dx))) - self.sc.body_radius - 1e-6
        return self.need + min(self.comfort, max(g0, 0.0))

    def choose_comfortable(self, x: np.ndarray, u: np.ndarray, next_state, proposal_ok: bool,
                           dx: np.ndarray | None = None) -> np.ndarray | None:
        """``choose`` with a soft preference for the comfort band (``comfort`` > 0).

        Called when the proposal u is not comfortable (``proposal_ok``: it passed the
        hard test all the same).  The tiers after the proposal are run as in ``choose``,
        each candidate kept only if it passes the hard test (``admissible``, unchanged)
        *and* the same test with distance ``comfort_need``: the first tier with a
        comfortable candidate wins, the closest to u within it (ties: nearer the goal).
        If no candidate of any tier is comfortable, the hard filter decides as without
        comfort: u itself when it passed the hard test, else ``choose``'s answer (from
        the same pass over the tiers).  The comfortable candidates are a subset of the
        hard-admissible ones by construction, so the preference can never admit a step
        the hard test rejects (tests/test_quality_bar.py checks it on random states near
        rectangles).  All tiers take part: with the small rotations alone, a drift
        toward a wall left every candidate deeper in the band and the hard filter let
        the disc skim it (docs/s1.md, measured).  ``dx``: as in ``choose``."""
        if dx is None and len(self.rects):
            dx = self.point_dist(x[None])
        need = self.comfort_need(dx if isinstance(dx, list) else dx[0]) if len(self.rects) else self.need
        comf, hard = self._search(x, u, next_state, dx, need, False)
        if comf is not None:
            return comf
        if proposal_ok:
            return np.clip(u, -self.sc.u_max, self.sc.u_max)
        return hard


class NeuralPlanner:
    """S1 planner: the trained policy, the safety filter, exact verification."""

    name = "NN"

    def __init__(self, model: "str | Path | dict | S1Policy", options: S1Options, hold: int | None = None,
                 settings: LoopSettings | None = None) -> None:
        """``options``: the run-time options (config ``s1.planner``; ``S1Options.from_config()``
        gives the shipped config's); ``hold`` overrides the model's, ``settings`` the loop's."""
        self.ood_profile: dict | None = None  # the training instances' profile (learning.ood), if stored
        if hasattr(model, "state_dict"):  # an S1Policy (torch) in memory: its current weights
            self.policy = NumpyPolicy(model.state_dict(), model.cfg)
        else:  # a checkpoint file (read without torch) or a checkpoint dict
            ckpt = read_checkpoint(model) if isinstance(model, (str, Path)) else model
            try:
                self.policy = NumpyPolicy.from_checkpoint(ckpt)
            except (ValueError, KeyError, TypeError) as exc:  # another network layout: name the file
                if not isinstance(model, (str, Path)):
                    raise
                raise ValueError(f"{model}: not an S1 checkpoint of this network layout: {exc}") from None
            self.ood_profile = ckpt.get("ood")
        self._configure(options, int(hold or self.policy.cfg.hold), self.policy.cfg.context_len, settings)
        self.lookahead = self.policy.cfg.subgoal  # (ours) a route-conditioned model steers at a sub-goal
        # WindowFeatures writes the features into the network's own float32 input buffers
        self._features = WindowFeatures(*self.policy.inputs(1))

    def _configure(self, options: S1Options, hold: int, context_len: int, settings: LoopSettings | None) -> None:
        """The rollout loop's settings, shared by every S1 that runs through it."""
        self.hold = hold
        self.L = context_len
        self.settings = settings or LoopSettings()
        self.options = options
        self.progress_window = int(options.progress_window) if options.progress_window else H_NEVER
        self.progress_distance = float(options.progress_distance)
        self.capture_radius = float(options.capture_radius)
        self.comfort_margin = float(options.comfort_margin)  # (ours) the filter's soft preference, 0 = off
        # None / 0: never suspended
        self.comfort_patience = int(options.comfort_patience) if options.comfort_patience else H_NEVER

        self.trace: list | None = None  # set to [] to record the run-time features of every query
        self._token = next(_TOKENS)
        self.escape = bool(options.escape)

    def ood_score(self, scenario: Scenario) -> float:
        """How far the instance lies outside the training instances (``learning.ood.score``:
        the largest |z| of its layout and drift features); ValueError without a stored profile."""
        if self.ood_profile is None:
            raise ValueError("this S1 checkpoint stores no OOD profile (trained before it was added): "
                             "retrain it to use the MC's ood_threshold")
        from ..learning.ood import score

        return scenario.cached(f"s1_ood_{self._token}", lambda: score(self.ood_profile, scenario))

    # ------------------------------------------------------------ per scenario
    def _prepare(self, scenario: Scenario) -> dict:
        def make() -> dict:
            return {
                "sit_bias": self.policy.situation_bias(situation_grid(scenario, self.policy.cfg.grid_n)),
                "goal": scenario.goal[None].astype(float),
                "coef": scenario.coef[None].astype(float),
                "coef_list": [float(v) for v in scenario.coef],
                "static": static_dynamics(scenario)[None].astype(float),
                "filter": SafetyFilter(scenario, escape=self.escape, comfort=self.comfort_margin),
            }
        # keyed by this planner (a process-wide counter): another model must not reuse the code
        return scenario.cached(f"s1_runtime_{self._token}", make)

    def propose(self, prep: dict, hist: np.ndarray, u_prev: np.ndarray, goal: np.ndarray | None = None) -> np.ndarray:
        """The network's control for the window hist (L, 2): u_prev + Δu (world frame).
        ``goal``: the goal input (the route sub-goal of a route-conditioned model), else the goal."""
        return np.array(self._propose(prep, hist, u_prev, goal))

    def _propose(self, prep: dict, hist: np.ndarray, u_prev, goal=None) -> tuple[float, float]:
        """``propose`` as two floats (u_prev and goal: arrays or pairs of floats).  The features
        are written straight into the network's input buffers by ``WindowFeatures``
        (bit-identical to ``compute_features``, ~7x faster); with ``trace`` on, by
        ``compute_features``."""
        if self.trace is None:
            c, s = self._features(hist, prep["goal"][0] if goal is None else goal, prep["coef_list"], prep["static"][0])
        else:
            f = compute_features(hist[None], prep["goal"] if goal is None else np.asarray(goal, dtype=float)[None],
                                 prep["coef"], prep["static"])
            self.trace.append(f)
            np.copyto(self._features.ctx, f.ctx)
            np.copyto(self._features.dyn, f.dyn)
            np.copyto(self._features.goal, f.goal)
            c, s = float(f.heading[0, 0]), float(f.heading[0, 1])
        du = self.policy.run(prep["sit_bias"])[0].tolist()
        return u_prev[0] + c * du[0] - s * du[1], u_prev[1] + s * du[0] + c * du[1]

    # ------------------------------------------------------------ rollout
    def plan(self, scenario: Scenario, budget_s: float = 60.0, warm_start: np.ndarray | None = None) -> Rollout:
        """Roll the policy out from the scenario's start (``warm_start`` is ignored)."""
        return self.rollout(scenario, budget_s)

    def rollout(self, scenario: Scenario, budget_s: float = 60.0, history: np.ndarray | None = None,
                u_prev: np.ndarray | None = None, monitor=None) -> Rollout:
        """``plan`` with the hooks the MC uses to resume S1 mid-course.

        ``history``: the positions before the start (oldest first, the start
        last; the context window is filled from it instead of "at rest");
        ``u_prev``: the control applied before the start; ``monitor``: a
        callable ``monitor(T, x) -> str`` checked at every network query,
        whose non-empty answer stops the rollout as "stalled" with that reason
        (the MC's online progress check, ``handover.RouteMonitor``)."""
        t0 = time.perf_counter()
        try:
            return self._plan(scenario, budget_s, t0, history, u_prev, monitor)
        except Exception as exc:  # one broken instance must not stop a batch
            return Rollout(np.array([scenario.start]), np.zeros((0, 2)), "error", self.name,
                           time.perf_counter() - t0, {}, f"{exc.__class__.__name__}: {exc}", source="S1",
                           confidence=0.0)

    def _plan(self, sc: Scenario, budget_s: float, t0: float, history: np.ndarray | None = None,
              u_start: np.ndarray | None = None, monitor=None) -> Rollout:
        prep = self._prepare(sc)
        filt: SafetyFilter = prep["filter"]
        c0, c1, c2, c3, c4, c5 = (float(v) for v in sc.coef)
        dt, um = float(sc.dt), float(sc.u_max)
        gx, gy = float(sc.goal[0]), float(sc.goal[1])
        xmin, xmax, ymin, ymax = sc.bounds
        tol2 = float(sc.goal_tol) ** 2
        has_rects = len(filt.rects) > 0
        need, ch_c, rects_c, body_r = filt.need, filt._ch, filt._rects_c, float(sc.body_radius)
        tanh, sin, hypot = math.tanh, math.sin, math.hypot

        def next_states(x: np.ndarray, us: np.ndarray) -> np.ndarray:
            # the filter's candidates are clipped already (np.clip is idempotent: not repeated)
            f = np.array([-c0 * tanh(x[0]) + c2 * sin(x[1]) + c3 * x[1], -c1 * tanh(x[1]) + c4 * sin(x[0]) + c5 * x[0]])
            return x[None] + dt * (us + f[None])

        H, L = int(sc.horizon), self.L
        # the context windows are views win[T:T+L] (no per-step shift): the initial window
        # (padded with the start, or ``history``) followed by the states after each step,
        # written at the queries
        win = np.empty((L + H, 2))
        win[:L] = sc.start
        filled = 0  # win[L + k] holds xs[k + 1] for k < filled (written at the queries)
        if history is not None and len(history):
            h = np.asarray(history, dtype=float).reshape(-1, 2)[-L:]
            win[L - len(h):L] = h
        x0, x1 = float(sc.start[0]), float(sc.start[1])
        xs, us = [(x0, x1)], []  # the states and controls, as pairs of floats
        u_prev = (0.0, 0.0) if u_start is None else tuple(float(v) for v in np.asarray(u_start, dtype=float).reshape(2))
        ux = uy = 0.0
        # point_dist of the current state as a list (the scalar fast path)
        point_dist_list, admissible_one = filt.point_dist_list, filt.admissible_one
        dx = point_dist_list(x0, x1)
        status, err = "timeout", f"horizon of {H} steps exhausted"
        interventions = evals = captured = 0
        cap2 = self.capture_radius ** 2
        carrot = SubgoalTracker(sc, self.lookahead).xy if self.lookahead > 0 else None
        capturing = False
        comfort, comfort_moved, comfort_margin = self.comfort_margin > 0.0, None, self.comfort_margin
        cpat = self.comfort_patience
        st = self.settings
        sw, sd = st.stall_window, st.stall_distance
        pw, pdist, hold, propose = self.progress_window, self.progress_distance, self.hold, self._propose
        best_d, best_t = hypot(x0 - gx, x1 - gy), 0
        T = 0
        for t in range(H):
            if (x0 - gx) ** 2 + (x1 - gy) ** 2 <= tol2:
                status, err = "reached", ""
                break
            if t % hold == 0:
                if time.perf_counter() - t0 > budget_s:
                    status, err = "timeout", f"wall-clock budget of {budget_s:g} s exceeded at step {t}"
                    break
                if monitor is not None and t > 0:
                    why = monitor(t, (x0, x1))
                    if why:
                        status, err = "stalled", why
                        break
                # (ours) terminal capture: near the goal with a clear line to it, steer
                # straight in rather than ask the network (which tends to orbit the goal)
                capturing = (cap2 > 0.0 and (x0 - gx) ** 2 + (x1 - gy) ** 2 <= cap2
                             and admissible_one(x0, x1, gx, gy, dx))
                if not capturing:
                    if filled < t:  # the states since the last query, into the window
                        win[L + filled:L + t] = xs[filled + 1:t + 1]
                        filled = t
                    p0, p1 = propose(prep, win[t:t + L], u_prev, None if carrot is None else carrot((x0, x1)))
                    ux, uy = min(um, max(-um, p0)), min(um, max(-um, p1))
                    evals += 1
            if capturing:  # the drift-compensating goal-directed control, fresh every step
                ux = min(um, max(-um, NOMINAL_GAIN * (gx - x0) - (-c0 * tanh(x0) + c2 * sin(x1) + c3 * x1)))
                uy = min(um, max(-um, NOMINAL_GAIN * (gy - x1) - (-c1 * tanh(x1) + c4 * sin(x0) + c5 * x0)))
                captured += 1
            # fast path: the held proposal, scalar dynamics and, per rectangle, the
            # Lipschitz bound (d(a) + d(b))/2 - L/2 < need before the exact test
            fx = -c0 * tanh(x0) + c2 * sin(x1) + c3 * x1
            fy = -c1 * tanh(x1) + c4 * sin(x0) + c5 * x0
            n0, n1 = x0 + dt * (ux + fx), x1 + dt * (uy + fy)
            ok = xmin <= n0 <= xmax and ymin <= n1 <= ymax
            db = None
            # (ours) the comfort preference, suspended after `comfort_patience` steps without
            # progress toward the goal (a gap too narrow for the band) until progress resumes
            comfort_on = comfort and t - best_t < cpat
            if ok and has_rects:  # per rectangle the Lipschitz bound, then the exact test (compiled)
                ok, comfortable, db = step_check(x0, x1, n0, n1, 0.5 * hypot(n0 - x0, n1 - x1), dx, ch_c, rects_c,
                                                 need, comfort_margin if comfort_on else None, body_r)
                if ok and comfortable is False:  # the proposal leaves the comfort band
                    u = filt.choose_comfortable(np.array([x0, x1]), np.array([ux, uy]), next_states,
                                                proposal_ok=True, dx=dx)
                    if u[0] != ux or u[1] != uy:  # replaced by a comfortable candidate
                        ok, comfort_moved = False, u
            if ok:
                a0, a1 = ux, uy
            elif comfort_moved is not None:
                interventions += 1
                a0, a1 = float(comfort_moved[0]), float(comfort_moved[1])
                n0, n1 = x0 + dt * (a0 + fx), x1 + dt * (a1 + fy)
                db, comfort_moved = None, None
            else:  # the proposal was rejected: the filter's tiers pick the control
                x_now, u_prop, dx_now = np.array([x0, x1]), np.array([ux, uy]), dx if has_rects else None
                if comfort_on:
                    u = filt.choose_comfortable(x_now, u_prop, next_states, proposal_ok=False, dx=dx_now)
                else:
                    u = filt.choose(x_now, u_prop, next_states, proposal_rejected=True, dx=dx_now)
                interventions += 1
                if u is None:
                    status, err = "infeasible", f"no admissible control at step {t}"
                    break
                a0, a1 = float(u[0]), float(u[1])
                n0, n1 = x0 + dt * (a0 + fx), x1 + dt * (a1 + fy)
                db = None
            dx = db if db is not None else point_dist_list(n0, n1)
            x0, x1 = n0, n1
            u_prev = (a0, a1)
            us.append(u_prev)
            xs.append((x0, x1))
            T = t + 1
            d = hypot(x0 - gx, x1 - gy)
            if d < best_d - pdist:
                best_d, best_t = d, T
            if T >= sw and hypot(x0 - xs[T - sw][0], x1 - xs[T - sw][1]) < sd:
                status, err = "stalled", f"moved less than {sd} m in {sw} steps"
                break
            if T - best_t >= pw:
                status, err = "stalled", f"no progress of {self.progress_distance} m toward the goal in {pw} steps"
                break

        else:
            if (x0 - gx) ** 2 + (x1 - gy) ** 2 <= tol2:
                status, err = "reached", ""
        states, controls = np.array(xs, dtype=float), np.array(us, dtype=float).reshape(-1, 2)
        # exact verification of the whole rollout (independent of the filter's fast path):
        # segments_clear_of_rects is path_clearance(states) >= r_body, with far pairs pruned
        if T > 0:
            clear = segments_clear_of_rects(states[:-1], states[1:], sc.obstacles, sc.body_radius)
            inside = in_bounds(states, sc.bounds)
            bad = np.flatnonzero(~clear | ~inside[1:])
            if len(bad):
                status, err = "collided", f"verification: segment {int(bad[0])} hits an obstacle or leaves the workspace"
        d0 = float(np.linalg.norm(sc.start - sc.goal))
        dT = float(np.linalg.norm(states[-1] - sc.goal))
        progress = 1.0 if status == "reached" else float(np.clip(1.0 - dT / max(d0, 1e-9), 0.0, 1.0))
        free = 1.0 - interventions / max(T, 1)
        conf = 0.5 * free + 0.5 * progress
        stats = {"net_evals": evals, "interventions": interventions, "intervention_rate": interventions / max(T, 1),
                 "progress": progress, "captured_steps": captured}
        return Rollout(states, controls, status, self.name, time.perf_counter() - t0, stats, err,
                       source="S1", confidence=conf)
