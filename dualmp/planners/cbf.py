"""System-2 CBF-QP safety filter (the paper's `safe_control`, docs/spec.md §CBF).

Each step solves   min ½‖u − u_ref‖²   s.t.  one barrier row per nearby
rectangle, the workspace rows and |u_i| ≤ u_max, with piqp through qpsolvers.

Why it is safe in discrete time.  The dynamics are Euler steps
x' = x + dt·(u + f(x)) with g = I, so the "hard" discrete condition
h(x) + dt·∇h(x)·(f + u) ≥ 0 is the first-order prediction of h(x').  Both
barriers used here are *convex* functions of the position (the exact signed
distance to a rectangle, and the superellipse gauge ((|dx|/a)^p + (|dy|/b)^p)^(1/p)),
so their linearisation is a lower bound: the condition implies h(x') ≥ 0, and
since the half-plane it defines is convex and contains x and x', the whole
executed segment stays outside the barrier's zero level set.  The superellipse
(exponent 10) around a box inflated by r_body + margin cuts the corners; at
reset we scale its semi-axes where needed so that it contains the rectangle
grown by r_body (checked on the rounded corners), so a feasible QP step keeps
the exact swept-disc distance ≥ r_body — the strict success check.  The
continuous form ∇h·(f + u) + γ·h ≥ 0 keeps the guarantee for γ·dt ≤ 1.
The QP is also recursively feasible wherever the drift can be cancelled
(|f_i| ≤ u_max): u = −f keeps every h and the position unchanged.  So an
infeasible QP means the drift overpowers the actuators (weak shear far from
y = 0) or the state already left the safe set (a previous fallback).

Default barrier: the exact signed distance minus (r_body + margin), not the
authors' superellipse.  Its safe set is exactly the free space of the guidance
route (the same rounded rectangles), so narrow gaps the route passes are open
to the filter too; the superellipse closed some of them (stalls in MB, DC; see
docs/cbf.md).  The margin (0.20) shrinks where
the route had to narrow its clearance or the start is closer to a wall.

u_ref tracks a look-ahead point (1.4 m) on the visibility-graph guidance route
(routing.guidance_route; `cbf_route` anchors the ends when the goal or start
lies closer to a wall than the route clearance), screened for a clear line of sight, at the largest
speed that the box bounds allow after compensating the known drift.

Fallback when the QP is infeasible or the solver fails: a slack-relaxed QP
(penalised violation of the barrier rows), then braking (u = clip(−f), i.e.
standing still as far as the actuators allow) if the relaxed step's own swept
disc would hit an obstacle and braking's would not.  Every fallback is counted
in `stats`; the controller never raises.
"""
from __future__ import annotations

from dataclasses import dataclass, asdict
import math
import time

import numpy as np
import pandas as pd
import qpsolvers

from ..dynamics import drift_np
from ..geometry import in_bounds, path_clearance, segment_rect_distance, signed_distance
from ..metrics import verify
from ..routing import arc_lengths, guidance_route, point_at, shortest_path
from ..scenario import Scenario
from .base import Rollout, run_closed_loop


@dataclass
class CBFSettings:
    """Knobs of the CBF-QP; defaults are the authors' (docs/spec.md §CBF) unless noted."""

    barrier: str = "distance"  # "distance" (exact signed distance; ours) or "superellipse" (authors)
    exponent: float = 10.0  # superellipse exponent p
    margin: float = 0.20  # inflation beyond the body radius
    adapt_margin: bool = True  # shrink the margin where the guidance route had to (narrow gaps)
    min_margin: float = 0.01  # never shrink below this
    condition: str = "discrete"  # "discrete": h + dt∇h·(f+u) ≥ 0; "continuous": ∇h·(f+u) + γh ≥ 0
    gamma: float = 8.0  # class-K gain of the continuous form (γ·dt ≤ 1 keeps the guarantee)
    lookahead: float = 1.4  # m along the route
    speed: float = 4.0  # cap on the nominal speed (m/s); the box bounds cap it further
    route_clearance: float = 0.45  # clearance of the guidance route
    cover_eps: float = 0.02  # superellipse must contain rect ⊕ (r_body + cover_eps)
    bounds_margin: float = 0.05  # keep the centre this far inside the workspace
    slack_weight: float = 1e4  # quadratic penalty on barrier violation in the relaxed QP
    constraint_tol: float = 1e-7  # a "solved" QP whose rows are violated by more is a failure
    row_eps: float = 1e-6  # barrier rows are tightened by this (solver tolerance)


# ---------------------------------------------------------------- barriers
def superellipse_axes(rects: np.ndarray, inflate_by: float, body_radius: float, p: float, cover_eps: float) -> np.ndarray:
    """Semi-axes (M, 2) of exponent-p superellipses around rectangles inflated by
    `inflate_by`, scaled up where needed so each contains rect ⊕ (body_radius + cover_eps).

    The superellipse cuts the box corners (by a factor 2^(-1/p) on the diagonal),
    which for large squares leaves the rounded corner uncovered; the gauge is
    convex, so its maximum over the rounded rectangle lies on the corner arcs,
    which we sample densely and rescale by the worst value.
    """
    if len(rects) == 0:
        return np.zeros((0, 2))
    half = 0.5 * (rects[:, 2:] - rects[:, :2])
    axes = half + inflate_by
    rr = body_radius + cover_eps
    ang = np.linspace(0.0, 0.5 * math.pi, 49)
    arc = rr * np.stack([np.cos(ang), np.sin(ang)], axis=-1)  # first-quadrant arc
    pts = half[:, None, :] + arc[None]  # (M, A, 2) relative to centre (symmetry: one quadrant)
    g = _gauge(pts / axes[:, None, :], p)  # (M, A)
    k = np.maximum(1.0, g.max(axis=1) * (1.0 + 1e-9))
    return axes * k[:, None]


def _gauge(t: np.ndarray, p: float) -> np.ndarray:
    """(|t_x|^p + |t_y|^p)^(1/p), computed without overflow."""
    a = np.abs(t)
    m = np.maximum(a.max(axis=-1), 1e-300)
    return m * (((a[..., 0] / m) ** p + (a[..., 1] / m) ** p) ** (1.0 / p))


def superellipse_h(x: np.ndarray, centres: np.ndarray, axes: np.ndarray, p: float) -> tuple[np.ndarray, np.ndarray]:
    """h (M,) = gauge − 1 and ∇h (M, 2) at one position x for every superellipse."""
    d = x[None, :] - centres
    t = d / axes
    g = _gauge(t, p)
    gs = np.maximum(g, 1e-12)
    grad = (np.abs(t) / gs[:, None]) ** (p - 1.0) * np.sign(d) / axes
    return g - 1.0, grad


def distance_h(x: np.ndarray, rects: np.ndarray, inflate_by: float) -> tuple[np.ndarray, np.ndarray]:
    """h (M,) = signed distance − inflate_by and its gradient (M, 2) (unit outside)."""
    c = 0.5 * (rects[:, :2] + rects[:, 2:])
    half = 0.5 * (rects[:, 2:] - rects[:, :2])
    d = x[None, :] - c
    q = np.abs(d) - half
    qp = np.maximum(q, 0.0)
    out = np.linalg.norm(qp, axis=1)
    inside = out <= 0.0
    sd = np.where(inside, q.max(axis=1), out)
    grad = np.where(out[:, None] > 0, qp / np.where(out > 0, out, 1.0)[:, None], 0.0) * np.sign(d)
    if inside.any():  # deepest axis inside the box
        ax = np.argmax(q, axis=1)
        gi = np.zeros_like(grad)
        gi[np.arange(len(gi)), ax] = np.where(d[np.arange(len(d)), ax] >= 0, 1.0, -1.0)
        grad = np.where(inside[:, None], gi, grad)
    return sd - inflate_by, grad


# ---------------------------------------------------------------- guidance
def _anchor(p: np.ndarray, rects: np.ndarray, bounds, clearance: float, radius: float, body_radius: float) -> np.ndarray | None:
    """The point nearest p, within `radius`, with `clearance` from every rectangle and
    a straight line to p keeping body_radius (p itself when it already qualifies)."""
    rho = np.linspace(0.0, radius, 9)[1:]
    ang = np.linspace(0.0, 2 * math.pi, 24, endpoint=False)
    cand = np.concatenate([p[None], (p + rho[:, None, None] * np.stack([np.cos(ang), np.sin(ang)], -1)[None]).reshape(-1, 2)])
    ok = in_bounds(cand, bounds) & (signed_distance(cand, rects).min(axis=1) >= clearance)
    if ok.any():
        ok &= segment_rect_distance(np.repeat(p[None], len(cand), 0), cand, rects).min(axis=1) >= body_radius
    return cand[int(np.argmax(ok))] if ok.any() else None


def cbf_route(scenario: Scenario, clearance: float = 0.45) -> tuple[np.ndarray, float]:
    """Guidance polyline and its clearance.  routing.guidance_route needs both ends
    to have the clearance; when the goal (or start) lies closer to a wall than that,
    route between anchor points next to them (within 0.8·goal_tol of the goal, 0.6 m
    of the start) and join the true ends.  Last resort: the straight line."""

    def make() -> tuple[np.ndarray, float]:
        r, rects = scenario.body_radius, scenario.obstacles
        if len(rects) == 0:
            return np.stack([scenario.start, scenario.goal]), clearance
        ends = np.stack([scenario.start, scenario.goal])
        if signed_distance(ends, rects).min() >= clearance:  # the common case: share the cached route
            route = guidance_route(scenario, clearance)
            if route is not None:
                return route.points, route.clearance
        for c in (clearance, 0.5 * (clearance + r), r * 1.02):
            c = max(c, r)
            s = _anchor(scenario.start, rects, scenario.bounds, c, 0.6, r)
            g = _anchor(scenario.goal, rects, scenario.bounds, c, 0.8 * scenario.goal_tol, r)
            if s is None or g is None:
                continue
            rt = shortest_path(s, g, rects, scenario.bounds, c)
            if rt is not None:
                pts = np.vstack([scenario.start[None], rt.points, scenario.goal[None]])
                keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9])
                return pts[keep], c
        return np.stack([scenario.start, scenario.goal]), clearance

    return scenario.cached(f"cbf_route_{clearance:.4f}", make)


# ---------------------------------------------------------------- controller
class CBFController:
    """Per-step CBF-QP safety filter around a route-tracking nominal controller."""

    def __init__(self, settings: CBFSettings | None = None) -> None:
        self.settings = settings or CBFSettings()
        if self.settings.barrier not in ("superellipse", "distance"):
            raise ValueError(f"unknown barrier {self.settings.barrier!r}")
        if self.settings.condition not in ("discrete", "continuous"):
            raise ValueError(f"unknown CBF condition {self.settings.condition!r}")
        self.stats: dict = {}

    # ------------------------------------------------------------ setup
    def reset(self, scenario: Scenario, warm_start: np.ndarray | None = None) -> None:
        """Route, inflation and barrier geometry for this scenario (warm_start is unused:
        the CBF is a reactive filter with no trajectory to seed)."""
        st = self.settings
        self.sc = scenario
        self.coef = scenario.coef
        self.dt, self.umax, self.r = scenario.dt, scenario.u_max, scenario.body_radius
        self.rects = scenario.obstacles
        pts, route_clear = cbf_route(scenario, st.route_clearance)
        self.route = pts
        self.cum = arc_lengths(pts)
        self.s = 0.0
        margin = st.margin
        if st.adapt_margin:
            room = route_clear - self.r
            if len(self.rects):
                room = min(room, float(signed_distance(scenario.start[None], self.rects).min()) - self.r)
            if room < margin:  # a gap (or the start) is narrower than the full inflation
                margin = max(room - 0.005, st.min_margin)
        self.margin = margin
        self.inflate_by = self.r + margin
        if len(self.rects):
            self.centres = 0.5 * (self.rects[:, :2] + self.rects[:, 2:])
            if st.barrier == "superellipse":
                self.axes = superellipse_axes(self.rects, self.inflate_by, self.r, st.exponent, st.cover_eps)
        lo = np.array([scenario.bounds[0], scenario.bounds[2]]) + st.bounds_margin
        hi = np.array([scenario.bounds[1], scenario.bounds[3]]) - st.bounds_margin
        self.lo, self.hi = lo, hi
        self.stats = {
            "steps": 0, "n_qp": 0, "qp_ms": [], "step_ms": [], "fallbacks": 0, "slack_used": 0,
            "brakes": 0, "solver_failures": 0, "active_rows_max": 0, "margin": margin,
        }

    # ------------------------------------------------------------ nominal controller
    def _progress(self, x: np.ndarray) -> float:
        """Arc length of the closest route point within a window around the last one,
        so the projection cannot jump to a distant part of a folded route."""
        a, b = self.route[:-1], self.route[1:]
        c0, c1 = self.cum[:-1], self.cum[1:]
        lo, hi = self.s - 1.0, self.s + 3.0
        seg = np.maximum(c1 - c0, 1e-12)
        t_lo = np.clip((lo - c0) / seg, 0.0, 1.0)
        t_hi = np.clip((hi - c0) / seg, 0.0, 1.0)
        ab = b - a
        t = np.sum((x - a) * ab, axis=1) / np.maximum(np.sum(ab * ab, axis=1), 1e-18)
        t = np.clip(t, t_lo, t_hi)
        proj = a + t[:, None] * ab
        dist = np.linalg.norm(proj - x, axis=1)
        dist = np.where((c1 >= lo) & (c0 <= hi), dist, np.inf)
        i = int(np.argmin(dist))
        return float(c0[i] + t[i] * seg[i])

    def _target(self, x: np.ndarray) -> np.ndarray:
        """Look-ahead route point, shortened until the line of sight is clear."""
        self.s = self._progress(x)
        fr = np.array([1.0, 0.7, 0.5, 0.3, 0.15, 0.08])
        cands = point_at(self.route, self.s + self.settings.lookahead * fr, self.cum)
        if len(self.rects) == 0:
            return cands[0]
        # a segment of length ≤ lookahead from x cannot come nearer than sd(x) − lookahead
        near = signed_distance(x[None], self.rects)[0] < self.settings.lookahead + self.r + self.margin
        if not near.any():
            return cands[0]
        d = segment_rect_distance(np.repeat(x[None], len(cands), 0), cands, self.rects[near]).min(axis=1)
        # tiers: a clear line for the disc; else (hugging a corner of a tight route,
        # where every chord dips below r) any line that does not cross an obstacle
        for need in (self.r + 0.5 * self.margin, 0.5 * self.r, 1e-9):
            ok = d >= need
            if ok.any():
                return cands[int(np.argmax(ok))]
        return cands[-1]

    def nominal(self, x: np.ndarray, f: np.ndarray) -> np.ndarray:
        """u_ref: head for the target at the largest admissible speed, drift compensated."""
        p = self._target(x)
        to = p - x
        dist = float(np.linalg.norm(to))
        if dist < 1e-9:
            return np.clip(-f, -self.umax, self.umax)
        d = to / dist
        # the largest alpha with |alpha·d_i − f_i| ≤ u_max on both axes
        lo_a, hi_a = -np.inf, np.inf
        for i in range(2):
            if abs(d[i]) < 1e-12:
                if abs(f[i]) > self.umax:
                    lo_a, hi_a = 1.0, 0.0
                continue
            a1, a2 = (f[i] - self.umax) / d[i], (f[i] + self.umax) / d[i]
            lo_a, hi_a = max(lo_a, min(a1, a2)), min(hi_a, max(a1, a2))
        if hi_a >= max(lo_a, 0.0) and hi_a > 0.0:
            return np.clip(min(self.settings.speed, hi_a) * d - f, -self.umax, self.umax)
        # the drift overpowers the actuators along d: push as hard as possible along d
        return self.umax * np.where(np.abs(d) > 1e-9, np.sign(d), 0.0)
    # ------------------------------------------------------------ constraints
    def constraints(self, x: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """Rows A u ≥ b that can bind for some u in the box (others are dropped:
        the exact test h + dt∇h·f − dt‖∇h‖₁u_max > 0 shows they hold for every u)."""
        st, dt, um = self.settings, self.dt, self.umax
        rows_a, rows_b = [], []
        n_obs = 0
        if len(self.rects):
            if st.barrier == "superellipse":
                h, gh = superellipse_h(x, self.centres, self.axes, st.exponent)
            else:
                h, gh = distance_h(x, self.rects, self.inflate_by)
            if st.condition == "discrete":
                a, b = dt * gh, -h - dt * (gh @ f)  # h + dt∇h·(f+u) ≥ 0
            else:
                a, b = gh, -st.gamma * h - gh @ f  # ∇h·(f+u) + γh ≥ 0
            b = b + st.row_eps * np.abs(a).sum(axis=1).clip(min=1.0)
            # a row can be violated by some u in the box iff min_u a·u = −‖a‖₁u_max < b
            bind = -np.abs(a).sum(axis=1) * um < b
            if bind.any():
                na = np.linalg.norm(a[bind], axis=1, keepdims=True).clip(min=1e-12)
                rows_a.append(a[bind] / na)
                rows_b.append(b[bind] / na[:, 0])
                n_obs = int(bind.sum())
        # workspace: lo ≤ x + dt(u + f) ≤ hi, exact linear rows
        nxt = x + dt * f
        for i in range(2):
            e = np.zeros(2)
            e[i] = 1.0
            if nxt[i] - dt * um < self.lo[i]:
                rows_a.append(e[None])
                rows_b.append(np.array([(self.lo[i] - nxt[i]) / dt]))
            if nxt[i] + dt * um > self.hi[i]:
                rows_a.append(-e[None])
                rows_b.append(np.array([(nxt[i] - self.hi[i]) / dt]))
        if not rows_a:
            return np.zeros((0, 2)), np.zeros(0), 0
        return np.concatenate(rows_a), np.concatenate(rows_b), n_obs

    # ------------------------------------------------------------ QPs
    def _solve(self, u_ref: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        um = self.umax
        lb, ub = np.full(2, -um), np.full(2, um)
        t0 = time.perf_counter()
        try:
            u = qpsolvers.solve_qp(np.eye(2), -u_ref, -A, -b, lb=lb, ub=ub, solver="piqp")
        except Exception:
            u = None
        self.stats["qp_ms"].append(1e3 * (time.perf_counter() - t0))
        self.stats["n_qp"] += 1
        if u is None or not np.all(np.isfinite(u)):
            return None
        tol = self.settings.constraint_tol
        if np.any(A @ u < b - tol) or np.any(np.abs(u) > um + tol):
            return None  # reported "solved" but violates the rows: treat as a failure
        return np.clip(u, -um, um)

    def _solve_slack(self, u_ref: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """min ½‖u − u_ref‖² + ½w‖s‖²  s.t. A u + s ≥ b, s ≥ 0, box: always feasible."""
        m, um, w = len(b), self.umax, self.settings.slack_weight
        P = np.diag(np.concatenate([np.ones(2), np.full(m, w)]))
        q = np.concatenate([-u_ref, np.zeros(m)])
        G = -np.hstack([A, np.eye(m)])
        lb = np.concatenate([np.full(2, -um), np.zeros(m)])
        ub = np.concatenate([np.full(2, um), np.full(m, np.inf)])
        t0 = time.perf_counter()
        try:
            z = qpsolvers.solve_qp(P, q, G, -b, lb=lb, ub=ub, solver="piqp")
        except Exception:
            z = None
        self.stats["qp_ms"].append(1e3 * (time.perf_counter() - t0))
        self.stats["n_qp"] += 1
        if z is None or not np.all(np.isfinite(z[:2])):
            return None
        return np.clip(z[:2], -um, um)

    def _segment_ok(self, x: np.ndarray, u: np.ndarray, f: np.ndarray) -> tuple[bool, float]:
        xn = x + self.dt * (u + f)
        if not in_bounds(xn, self.sc.bounds)[0]:
            return False, -np.inf
        if len(self.rects) == 0:
            return True, np.inf
        c = float(path_clearance(np.stack([x, xn]), self.rects).min())
        return c >= self.r, c

    # ------------------------------------------------------------ step
    def control(self, state: np.ndarray, t: int) -> np.ndarray:
        t0 = time.perf_counter()
        x = np.asarray(state, dtype=float)
        f = drift_np(x, self.coef)
        u_ref = self.nominal(x, f)
        A, b, n_obs = self.constraints(x, f)
        st = self.stats
        st["steps"] += 1
        st["active_rows_max"] = max(st["active_rows_max"], n_obs)
        if len(b) == 0:
            u = np.clip(u_ref, -self.umax, self.umax)  # the box projection is the exact QP optimum
        else:
            u = self._solve(u_ref, A, b)
            if u is None:
                st["fallbacks"] += 1
                u = self._fallback(x, f, u_ref, A, b)
        st["step_ms"].append(1e3 * (time.perf_counter() - t0))
        return u

    def _fallback(self, x: np.ndarray, f: np.ndarray, u_ref: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Relaxed QP, or braking when the relaxed step itself would collide."""
        brake = np.clip(-f, -self.umax, self.umax)
        us = self._solve_slack(u_ref, A, b)
        if us is None:
            self.stats["solver_failures"] += 1
            self.stats["brakes"] += 1
            return brake
        ok_s, _ = self._segment_ok(x, us, f)
        if not ok_s:
            ok_b, _ = self._segment_ok(x, brake, f)
            if ok_b:
                self.stats["brakes"] += 1
                return brake
        self.stats["slack_used"] += 1
        return us


def summarise_stats(stats: dict) -> dict:
    """Scalar statistics (median/p90 times, counts) from a controller's raw stats."""
    out = {k: v for k, v in stats.items() if not isinstance(v, list)}
    for key in ("qp_ms", "step_ms"):
        v = np.asarray(stats.get(key, []), dtype=float)
        out[f"{key[:-3]}_median_ms"] = float(np.median(v)) if len(v) else math.nan
        out[f"{key[:-3]}_p90_ms"] = float(np.percentile(v, 90)) if len(v) else math.nan
    return out


class CBFPlanner:
    """The stand-alone CBF System-2 (paper Table 1 "CBF")."""

    name = "CBF"

    def __init__(self, settings: CBFSettings | None = None) -> None:
        self.settings = settings or CBFSettings()

    def plan(self, scenario: Scenario, budget_s: float = 60.0, warm_start: np.ndarray | None = None) -> Rollout:
        ctrl = CBFController(self.settings)
        ro = run_closed_loop(ctrl, scenario, budget_s, self.name, warm_start)
        ro.stats = summarise_stats(ctrl.stats)
        ro.stats["settings"] = asdict(self.settings)
        return ro


# ---------------------------------------------------------------- benchmark
def bench_cbf(scenarios: list[Scenario], settings: CBFSettings | None = None, budget_s: float = 60.0) -> pd.DataFrame:
    """One row per instance: strict success (metrics.verify), planning time, per-step
    QP times, fallbacks.  A benchmark, not a test: timings depend on the machine."""
    planner = CBFPlanner(settings)
    rows = []
    for sc in scenarios:
        ro = planner.plan(sc, budget_s=budget_s)
        chk = verify(sc, ro.states)
        s = ro.stats
        rows.append({
            "instance_id": sc.instance_id, "family": sc.family, "regime": sc.drift.regime,
            "success": bool(chk.success), "status": ro.status,
            "reached_goal": chk.reached_goal, "collision_free": chk.collision_free,
            "min_clearance": chk.min_clearance, "path_length": chk.path_length,
            "runtime_ms": 1e3 * ro.wall_time_s, "steps": ro.steps,
            "qp_median_ms": s.get("qp_median_ms"), "qp_p90_ms": s.get("qp_p90_ms"),
            "step_median_ms": s.get("step_median_ms"), "step_p90_ms": s.get("step_p90_ms"),
            "n_qp": s.get("n_qp"), "fallbacks": s.get("fallbacks"), "brakes": s.get("brakes"),
            "margin": s.get("margin"), "error": ro.error,
        })
    return pd.DataFrame(rows)
