"""Tight scenarios: what users bring, which the benchmark families never contain.

The families keep start and goal at least 0.9 m from every rectangle inside a
20 × 20 (or 60 × 60) square.  Here everything sits at the edge of what the
disc allows: workspaces of other sizes and aspect ratios (not necessarily
around the origin), 0–20 rectangles, starts and goals r_body + 1 mm …
r_body + 0.5 m from the nearest rectangle, gaps and corridors just wider than
the disc, goals on the workspace edge, and every drift regime (or none).

`tight_scenario(rng)` draws one; the fuzzer (tests/test_robust.py) feeds it
hypothesis-drawn seeds and knobs, and `robust_set` is the benchmark's fixed
set (`dualmp bench robust`).  A draw is a valid query (start and goal in the
workspace and more than r_body from every rectangle) but need not have a path:
its ref_length is then NaN, and `routing.path_problem` says why.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from ..dynamics import Drift, drift_np
from ..geometry import in_bounds, min_signed_distance
from ..scenario import Scenario
from ..userscenario import fill_reference

KINDS = ("boxes", "gap", "zigzag", "corridor")
REGIMES = ("none", "sink", "rotate_cw", "rotate_ccw", "weak_shear")
# parameter ranges of the regimes (config/config.yaml's `drift` section)
DRIFT_RANGES = {
    "sink": {"a": (0.25, 0.85), "b": (0.25, 0.85), "s": (-0.6, 0.6)},
    "rotate_cw": {"d": (0.25, 0.75), "omega": (0.8, 1.9)},
    "rotate_ccw": {"d": (0.25, 0.75), "omega": (0.8, 1.9)},
    "weak_shear": {"a": (0.35, 0.9), "b": (0.35, 0.9), "s": (-0.9, 0.9)},
}
MIN_CLEAR = 1e-3  # m beyond r_body: the tightest legal start or goal we draw


@dataclass(frozen=True)
class TightSpec:
    """What a draw may contain (defaults: the ranges the robustness benchmark draws from)."""

    width: tuple[float, float] = (3.0, 40.0)  # workspace width (m)
    aspect: tuple[float, float] = (0.25, 4.0)  # height / width, log-uniform
    max_rects: int = 20
    clear: tuple[float, float] = (MIN_CLEAR, 0.5)  # start/goal clearance beyond r_body, log-uniform
    gap_extra: tuple[float, float] = (0.02, 0.3)  # a narrow gap is 2·r_body + this, log-uniform
    drift_cap: float | None = 0.6  # scale the drift down to at most this x u_max per axis (None: as drawn)
    edge_goal: float = 0.3  # probability of a goal within 0.3 m of the workspace edge
    body_radius: float = 0.25
    u_max: float = 3.0
    dt: float = 0.075
    horizon: int = 900
    goal_tol: float = 0.5


def _logu(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _workspace(rng: np.random.Generator, spec: TightSpec) -> tuple[float, float, float, float]:
    w = float(rng.uniform(*spec.width))
    h = float(np.clip(w * _logu(rng, *spec.aspect), 2.5, 45.0))
    x0 = float(rng.uniform(-w, 0.25 * w))  # mostly around the origin, sometimes off it
    y0 = float(rng.uniform(-h, 0.25 * h))
    return (round(x0, 3), round(x0 + w, 3), round(y0, 3), round(y0 + h, 3))


def _boxes(rng: np.random.Generator, b, n: int) -> list[list[float]]:
    """n random rectangles inside the workspace: blocks and thin walls."""
    xmin, xmax, ymin, ymax = b
    w, h = xmax - xmin, ymax - ymin
    out = []
    for _ in range(n):
        if rng.random() < 0.3:  # a thin wall, either way
            long, thin = rng.uniform(0.2, 0.6) * max(w, h), rng.uniform(0.1, 0.5)
            sx, sy = (long, thin) if rng.random() < 0.5 else (thin, long)
        else:
            sx, sy = (rng.uniform(0.2, 0.25 * min(w, h) + 0.3) for _ in range(2))
        cx, cy = rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)
        out.append([max(cx - sx / 2, xmin), max(cy - sy / 2, ymin), min(cx + sx / 2, xmax), min(cy + sy / 2, ymax)])
    return out


def _wall(axis: int, at: float, t: float, lo: float, hi: float, gaps: list[tuple[float, float]]) -> list[list[float]]:
    """A wall across the workspace (axis 0: at x = `at`, running along y) with gaps (centre, width)."""
    pieces, a = [], lo
    for c, gw in sorted(gaps):
        if c - gw / 2 > a:
            pieces.append((a, c - gw / 2))
        a = max(a, c + gw / 2)
    if a < hi:
        pieces.append((a, hi))
    if axis == 0:
        return [[at - t / 2, p, at + t / 2, q] for p, q in pieces]
    return [[p, at - t / 2, q, at + t / 2] for p, q in pieces]


def _layout(rng: np.random.Generator, kind: str, b, spec: TightSpec) -> tuple[list[list[float]], int]:
    """Rectangles of one kind and the axis (0: x, 1: y) along which start and goal are
    separated (-1: anywhere)."""
    xmin, xmax, ymin, ymax = b
    r = spec.body_radius
    narrow = lambda: 2 * r + _logu(rng, *spec.gap_extra)  # noqa: E731
    if kind == "boxes":
        return _boxes(rng, b, int(rng.integers(0, spec.max_rects + 1))), -1
    axis = 0 if (xmax - xmin) >= (ymax - ymin) else 1  # walls across the long side
    lo, hi = (ymin, ymax) if axis == 0 else (xmin, xmax)
    a0, a1 = (xmin, xmax) if axis == 0 else (ymin, ymax)
    if kind == "gap":
        at, t = rng.uniform(a0 + 0.3 * (a1 - a0), a0 + 0.7 * (a1 - a0)), rng.uniform(0.1, 1.0)
        k = int(rng.integers(1, 3))
        gaps = [(rng.uniform(lo + 0.5, hi - 0.5), narrow()) for _ in range(k)]
        rects = _wall(axis, at, t, lo, hi, gaps)
        return rects + _boxes(rng, b, int(rng.integers(0, min(6, spec.max_rects - len(rects)) + 1))), axis
    if kind == "zigzag":
        k = int(rng.integers(2, 5))
        ats = np.linspace(a0, a1, k + 2)[1:-1]
        rects, side = [], 1 if rng.random() < 0.5 else -1
        for at in ats:
            t = rng.uniform(0.1, min(0.8, 0.3 * (a1 - a0) / (k + 1)))
            gw = narrow() if rng.random() < 0.6 else 2 * r + rng.uniform(0.3, 1.0)
            c = (hi - 0.3 - gw / 2) if side > 0 else (lo + 0.3 + gw / 2)
            rects += _wall(axis, float(at), t, lo, hi, [(c, gw)])
            side = -side
        return rects[: spec.max_rects], axis
    # corridor: two long rectangles leaving a lane just wider than the disc
    width = narrow()
    mid, length = rng.uniform(lo + 1.0, hi - 1.0), rng.uniform(0.3, 0.7) * (a1 - a0)
    s0 = rng.uniform(a0 + 0.5, a1 - 0.5 - length)
    t = rng.uniform(0.2, 1.5)
    pa = [mid - width / 2 - t, mid - width / 2]
    pb = [mid + width / 2, mid + width / 2 + t]
    if axis == 0:
        rects = [[s0, pa[0], s0 + length, pa[1]], [s0, pb[0], s0 + length, pb[1]]]
    else:
        rects = [[pa[0], s0, pa[1], s0 + length], [pb[0], s0, pb[1], s0 + length]]
    rects = [[max(q[0], xmin), max(q[1], ymin), min(q[2], xmax), min(q[3], ymax)] for q in rects]
    return rects + _boxes(rng, b, int(rng.integers(0, 5))), axis


def _tight_point(rng: np.random.Generator, rects: np.ndarray, b, spec: TightSpec, edge: bool,
                 half: tuple[int, float, float] | None = None) -> np.ndarray | None:
    """A point r_body + clear from one rectangle (clear log-uniform), or within 0.3 m of
    the workspace edge when `edge`; more than r_body + MIN_CLEAR from every rectangle.
    `half` = (axis, mid, sign): only points with sign·(p[axis] − mid) > 0."""
    xmin, xmax, ymin, ymax = b
    r = spec.body_radius
    for _ in range(60):
        if edge or len(rects) == 0:
            e = rng.uniform(0.0, 0.3)
            side = int(rng.integers(4))
            u = rng.random()
            p = np.array([[xmin + e, ymin + u * (ymax - ymin)], [xmax - e, ymin + u * (ymax - ymin)],
                          [xmin + u * (xmax - xmin), ymin + e], [xmin + u * (xmax - xmin), ymax - e]][side])
        else:
            q = rects[int(rng.integers(len(rects)))]
            off = spec.body_radius + _logu(rng, *spec.clear)
            if rng.random() < 0.25:  # off a corner, in its exterior quarter
                cx, cy = q[[0, 2][int(rng.integers(2))]], q[[1, 3][int(rng.integers(2))]]
                sx, sy = (1.0 if cx == q[2] else -1.0), (1.0 if cy == q[3] else -1.0)
                ang = rng.uniform(0, 0.5 * math.pi)
                p = np.array([cx + sx * off * math.cos(ang), cy + sy * off * math.sin(ang)])
            else:  # off a side, anywhere along it
                side = int(rng.integers(4))
                u = rng.random()
                x, y = q[0] + u * (q[2] - q[0]), q[1] + u * (q[3] - q[1])
                p = np.array([[q[0] - off, y], [q[2] + off, y], [x, q[1] - off], [x, q[3] + off]][side])
        p = np.round(p, 4)
        if not in_bounds(p, b)[0] or (half is not None and half[2] * (p[half[0]] - half[1]) <= 0):
            continue
        if len(rects) and float(min_signed_distance(p[None], rects)[0]) <= r + MIN_CLEAR:
            continue
        return p
    return None


def _drift(rng: np.random.Generator, b, spec: TightSpec) -> Drift:
    regime = REGIMES[int(rng.integers(len(REGIMES)))]
    if regime == "none":
        return Drift("sink", a=0.0, b=0.0, shear=0.0)
    q = DRIFT_RANGES[regime]
    u = lambda k: float(rng.uniform(*q[k]))  # noqa: E731
    if regime in ("rotate_cw", "rotate_ccw"):
        d = Drift(regime, damp=u("d"), omega=u("omega"))
    else:
        d = Drift(regime, a=u("a"), b=u("b"), shear=u("s"))
    if spec.drift_cap is None:
        return d
    xs = np.linspace(b[0], b[1], 25)
    ys = np.linspace(b[2], b[3], 25)
    X, Y = np.meshgrid(xs, ys)
    f = np.abs(drift_np(np.stack([X, Y], -1), d.coefficients())).max()
    k = min(1.0, spec.drift_cap * spec.u_max / max(f, 1e-12))
    if k >= 1.0:
        return d
    # the coefficients are linear in the parameters: scaling them all scales the field
    s = lambda v: round(float(v) * k, 6) if math.isfinite(v) else v  # noqa: E731
    return Drift(d.regime, a=s(d.a), b=s(d.b), shear=s(d.shear), damp=s(d.damp), omega=s(d.omega))


def tight_scenario(rng: np.random.Generator, spec: TightSpec | None = None, kind: str | None = None,
                   instance_id: str = "tight", index: int = 0) -> Scenario:
    """One tight query (see the module docstring); ref_length and difficulty filled
    (ref_length NaN when the disc has no path)."""
    spec = spec or TightSpec()
    for _ in range(200):
        b = _workspace(rng, spec)
        k = kind or KINDS[int(rng.integers(len(KINDS)))]
        rects, axis = _layout(rng, k, b, spec)
        rects = np.array([q for q in rects if q[2] - q[0] > 1e-3 and q[3] - q[1] > 1e-3]).reshape(-1, 4)
        rects = np.round(rects, 4)
        halves = [None, None]
        if axis >= 0:  # walls across the long side: start and goal on either side of the middle
            mid, sign = 0.5 * (b[2 * axis] + b[2 * axis + 1]), (1.0 if rng.random() < 0.5 else -1.0)
            halves = [(axis, mid, sign), (axis, mid, -sign)]
        start = _tight_point(rng, rects, b, spec, rng.random() < 0.15, halves[0])
        goal = _tight_point(rng, rects, b, spec, rng.random() < spec.edge_goal, halves[1])
        if start is None or goal is None or np.linalg.norm(goal - start) < spec.goal_tol + 0.5:
            continue
        sc = Scenario(bounds=b, start=start, goal=goal, obstacles=rects, drift=_drift(rng, b, spec),
                      u_max=spec.u_max, dt=spec.dt, horizon=spec.horizon, goal_tol=spec.goal_tol,
                      body_radius=spec.body_radius, instance_id=instance_id, family="tight",
                      split=k, index=index)
        fill_reference(sc)
        return sc
    raise RuntimeError("no valid tight scenario in 200 draws")  # not reached for the default spec


def robust_set(n: int, seed: int = 15, spec: TightSpec | None = None) -> list[Scenario]:
    """The robustness benchmark's fixed set: n tight scenarios, the kinds in turn,
    each from its own rng (SeedSequence([seed, index])), so the set is reproducible
    and any prefix of it is the same."""
    out = []
    for i in range(n):
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), i]))
        out.append(tight_scenario(rng, spec, KINDS[i % len(KINDS)], f"tight-{i:04d}", i))
    return out
