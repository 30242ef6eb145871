"""Shortest collision-free paths for the robot disc: L_ref and guidance routes.

The free space of a disc of radius c among rectangles is the complement of
rounded rectangles (Minkowski sums).  Its shortest paths are straight segments
tangent to the rounded corners, so we search a visibility graph whose nodes
are the vertices of polygons circumscribing each rounded corner (edges tangent
every 15°, so edges between neighbours keep clearance c).  Every edge is checked with
the exact segment–rectangle distance, so each returned path is truly
collision-free, and its length exceeds the true shortest by at most the chord
error on the arcs (< 0.6 % of the arc part).  This replaces the octile grid
search of the authors (which overestimates by up to ~8 %); see docs/deviations.md.
"""
from __future__ import annotations

from dataclasses import dataclass
import heapq
import math

import numpy as np

from .geometry import (Bounds, as_rects, in_bounds, min_signed_distance, segment_rect_distance,
                       segments_clear_of_rects, signed_distance)

ARC_STEP = math.radians(15.0)
REPROJECT_DISTANCE = 1.0  # m: farther than this from the local window, project onto the whole forward route


@dataclass(frozen=True)
class Route:
    points: np.ndarray  # (K, 2) polyline, start to goal
    length: float
    clearance: float


def _corner_nodes(rects: np.ndarray, clearance: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices of a polygon circumscribing the rounded exterior quarter of every
    rectangle corner, and their unit radial directions (from the corner).

    The polygon's edges touch the circle of radius c at 0°, 15°, …, 90° of the
    quarter: its inner vertices lie at 7.5° + 15°·k and radius c/cos 7.5°, its two
    end vertices at 0° and 90° and radius c, i.e. on the lines offset by c from
    the rectangle's sides.  End vertices at radius c (not c/cos 7.5°) keep
    corridors of width just above 2c passable: nodes pushed out to c/cos 7.5°
    would sit closer than c to a neighbour across such a corridor and be dropped.
    """
    if len(rects) == 0:
        return np.zeros((0, 2)), np.zeros((0, 2))
    n_inner = int(round((math.pi / 2) / ARC_STEP))
    grow = 1 + 1e-6  # a hair outside, so that every polygon edge keeps clearance c exactly
    R = clearance / math.cos(ARC_STEP / 2) * grow + 1e-9
    r_end = clearance * grow + 1e-9
    offs = np.concatenate([[0.0], ARC_STEP * (np.arange(n_inner) + 0.5), [math.pi / 2]])
    radii = np.concatenate([[r_end], np.full(n_inner, R), [r_end]])
    # corners and the start angle of their exterior quarter
    corners = [((0, 1), math.pi), ((2, 1), 1.5 * math.pi), ((2, 3), 0.0), ((0, 3), 0.5 * math.pi)]
    pts, rad = [], []
    for (ix, iy), a0 in corners:
        ang = a0 + offs
        unit = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
        c = rects[:, [ix, iy]]  # (M, 2)
        pts.append((c[:, None, :] + (radii[:, None] * unit)[None]).reshape(-1, 2))
        rad.append(np.broadcast_to(unit[None], (len(rects), len(offs), 2)).reshape(-1, 2))
    return np.concatenate(pts), np.concatenate(rad)


# A taut path bends at a polygon vertex only along a supporting line, within
# half the turning angle of the tangent: |direction · radial| <= sin(step/2).
_TANGENT_TOL = math.sin(ARC_STEP / 2) + 0.02


def _visible(a: np.ndarray, b: np.ndarray, rects: np.ndarray, clearance: float, chunk: int = 8192) -> np.ndarray:
    """(S,) boolean: segment a[i]-b[i] keeps at least `clearance` from every rectangle."""
    if len(rects) == 0:
        return np.ones(len(a), dtype=bool)
    ok = np.empty(len(a), dtype=bool)
    for i in range(0, len(a), chunk):
        ok[i:i + chunk] = segments_clear_of_rects(a[i:i + chunk], b[i:i + chunk], rects, clearance)
    return ok


class _EdgeVisibility:
    """`_visible(pts[u], pts[v])` for the edges u → v that `_lazy_astar` tests,
    computed in batches.

    One `_visible` call per expansion spends its time on numpy's per-call
    overhead, not on its few hundred (segment, rectangle) pairs.  So when an
    expansion of u finds no precomputed edges, the edges out of the next `batch`
    open nodes not yet covered, taken in order of |start − v| + |v − goal| (the
    order in which A* tends to reach them), are computed in the same call: all
    their edges to open nodes that pass the tangent test with a little slack, a
    superset of what their own expansion will test (nodes only ever close).
    Every segment keeps the orientation u → v of the test, and `_visible` gives
    each segment its exact answer whatever else is in the call, so the answers
    are those of one `_visible` call per expansion.  A tested edge that was not
    precomputed (a rounding difference in the tangent test) is computed then.
    """

    _SLACK = 1e-9

    def __init__(self, pts: np.ndarray, radial: np.ndarray, rects: np.ndarray, clearance: float, batch: int = 32):
        self.pts, self.radial, self.rects, self.clearance, self.batch = pts, radial, rects, clearance, batch
        self.known: dict[int, np.ndarray] = {}  # v -> (n,) bool: edge v → x computed
        self.vis: dict[int, np.ndarray] = {}  # v -> (n,) bool: edge v → x keeps the clearance
        self.covered = np.zeros(len(pts), dtype=bool)  # nodes with precomputed edges
        lower = np.linalg.norm(pts - pts[0], axis=1) + np.linalg.norm(pts - pts[1], axis=1)
        self.order = np.argsort(lower, kind="stable")

    def _tangent_edges(self, w: np.ndarray, closed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Edges (src, dst) from the nodes w to the open nodes that pass the tangent
        test of `_lazy_astar` at both ends, loosened by _SLACK (and multiplied by |diff|)."""
        cand = np.flatnonzero(~closed)
        p, q = self.pts[w], self.pts[cand]
        dx, dy = q[None, :, 0] - p[:, None, 0], q[None, :, 1] - p[:, None, 1]  # (W, C)
        lim = (_TANGENT_TOL + self._SLACK) * np.sqrt(dx * dx + dy * dy)
        rw, rc = self.radial[w], self.radial[cand]
        tangent = np.abs(dx * rw[:, None, 0] + dy * rw[:, None, 1]) <= lim
        tangent &= np.abs(dx * rc[None, :, 0] + dy * rc[None, :, 1]) <= lim
        tangent &= cand[None] != w[:, None]
        i, j = np.nonzero(tangent)
        return w[i], cand[j]

    def __call__(self, u: int, cand: np.ndarray, closed: np.ndarray) -> np.ndarray:
        """(len(cand),) boolean: the edges u → cand keep the clearance.  Called once
        per node u, when it is expanded (u is closed already)."""
        row = self.known.pop(u, None)
        if row is not None:
            vis = self.vis.pop(u)
            miss = cand[~row[cand]]
            if len(miss):
                vis[miss] = _visible(np.repeat(self.pts[u][None], len(miss), axis=0), self.pts[miss],
                                     self.rects, self.clearance)
            return vis[cand]
        w = self.order[~closed[self.order] & ~self.covered[self.order]][: self.batch]
        src, dst = self._tangent_edges(w, closed)
        ok = _visible(self.pts[np.concatenate([np.full(len(cand), u), src])],
                      self.pts[np.concatenate([cand, dst])], self.rects, self.clearance)
        n = len(self.pts)
        slot = np.empty(n, dtype=np.intp)
        slot[w] = np.arange(len(w))
        known = np.zeros((len(w), n), dtype=bool)
        vis = np.zeros((len(w), n), dtype=bool)
        known[slot[src], dst] = True
        vis[slot[src], dst] = ok[len(cand):]
        self.covered[w] = True
        for v, kr, vr in zip(w.tolist(), known, vis):
            self.known[v], self.vis[v] = kr, vr
        return ok[: len(cand)]


def _lazy_astar(pts: np.ndarray, radial: np.ndarray, rects: np.ndarray, clearance: float,
                batch: int = 32) -> list[int] | None:
    """A* from node 0 (start) to node 1 (goal) on the visibility graph.

    Edges are tested only out of expanded nodes, and only along supporting
    (tangent) directions at both corner ends, so most of the O(n²) edges are
    never looked at.  `radial` is zero for the start and goal (no restriction).
    `batch`: how many other nodes' edges to compute along (see _EdgeVisibility);
    it changes the speed only, never the result.
    """
    n = len(pts)
    g = np.full(n, np.inf)
    prev = np.full(n, -1)
    closed = np.zeros(n, dtype=bool)
    hdist = np.linalg.norm(pts - pts[1], axis=1)
    g[0] = 0.0
    heap = [(hdist[0], 0)]
    visible = _EdgeVisibility(pts, radial, rects, clearance, batch)
    while heap:
        _, u = heapq.heappop(heap)
        if closed[u]:
            continue
        if u == 1:
            path = [1]
            while path[-1] != 0:
                path.append(int(prev[path[-1]]))
            return path[::-1]
        closed[u] = True
        cand = np.flatnonzero(~closed)
        diff = pts[cand] - pts[u]
        # np.linalg.norm(diff, axis=1) and (dirs * rc).sum(axis=1), spelled out on the
        # columns (the same two products and one sum, so the same values, faster)
        d = np.sqrt(diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1])
        dirs = diff / np.maximum(d, 1e-12)[:, None]
        rc = radial[cand]
        tangent = (np.abs(dirs @ radial[u]) <= _TANGENT_TOL) & (
            np.abs(dirs[:, 0] * rc[:, 0] + dirs[:, 1] * rc[:, 1]) <= _TANGENT_TOL)
        better = tangent & (g[u] + d < g[cand])
        cand, d = cand[better], d[better]
        if len(cand) == 0:
            continue
        vis = visible(u, cand, closed)
        for v, dv in zip(cand[vis], d[vis]):
            g[v] = g[u] + dv
            prev[v] = u
            heapq.heappush(heap, (g[v] + hdist[v], int(v)))
    return None


def shortest_path(
    start: np.ndarray, goal: np.ndarray, rects: np.ndarray, bounds: Bounds, clearance: float
) -> Route | None:
    """Shortest polyline from start to goal keeping `clearance` from every rectangle
    and staying in the workspace; None when start or goal is blocked or no path exists."""
    rects = as_rects(rects)
    s, g = np.asarray(start, float), np.asarray(goal, float)
    ends = np.stack([s, g])
    if len(rects) and (min_signed_distance(ends, rects) < clearance).any():
        return None
    if not in_bounds(ends, bounds).all():
        return None
    if _visible(s[None], g[None], rects, clearance)[0]:
        return Route(ends, float(np.linalg.norm(g - s)), clearance)
    nodes, radial = _corner_nodes(rects, clearance)
    keep = in_bounds(nodes, bounds) & (min_signed_distance(nodes, rects) >= clearance)
    pts = np.concatenate([ends, nodes[keep]])
    rad = np.concatenate([np.zeros((2, 2)), radial[keep]])
    idx = _lazy_astar(pts, rad, rects, clearance)
    if idx is None:
        return None
    poly = pts[idx]
    return Route(poly, float(np.linalg.norm(np.diff(poly, axis=0), axis=1).sum()), clearance)


def reference_route(scenario) -> Route | None:
    """The shortest path for the bare robot disc: its length is L_ref."""
    return scenario.cached(
        "ref_route",
        lambda: shortest_path(scenario.start, scenario.goal, scenario.obstacles, scenario.bounds, scenario.body_radius),
    )


def guidance_route(scenario, clearance: float = 0.45) -> Route | None:
    """A route with extra clearance for planners to track; narrows the margin
    step by step where a gap is too tight, down to the bare body radius."""

    def make():
        r = scenario.body_radius
        for c in (clearance, 0.5 * (clearance + r), r * 1.02):
            route = shortest_path(scenario.start, scenario.goal, scenario.obstacles, scenario.bounds, max(c, r))
            if route is not None:
                return route
        return None

    return scenario.cached(f"guidance_route_{clearance:.4f}", make)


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


def anchored_route(scenario, clearance: float = 0.45) -> Route | None:
    """A route for an end closer to a wall than the clearance: the shortest path with
    that clearance (narrowed like `guidance_route`) between anchor points next to the
    ends (within 0.6 m of the start, 0.8·goal_tol of the goal), joined to the true
    ends by straight segments that keep the body radius.  `clearance` of the result
    is the path's, not the joins'.  None when no anchors or no path exist."""

    def make() -> Route | None:
        r, rects = scenario.body_radius, scenario.obstacles
        if len(rects) == 0:
            return None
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
                pts = pts[keep]
                return Route(pts, float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()), c)
        return None

    return scenario.cached(f"anchored_route_{clearance:.4f}", make)


def goal_region_route(scenario) -> Route | None:
    """The reference route or, when the goal point itself is closer than r_body to a
    rectangle (a hand-written scenario may put it there), the shortest route to a
    point of the goal region (within goal_tol) that the disc can stand on: success
    only asks for the goal region.  None when the disc has no way into it."""

    def make() -> Route | None:
        route = reference_route(scenario)
        r, rects = scenario.body_radius, scenario.obstacles
        if route is not None or not len(rects) or min_signed_distance(scenario.goal[None], rects)[0] >= r:
            return route
        if min_signed_distance(scenario.start[None], rects)[0] < r or not in_bounds(scenario.start, scenario.bounds)[0]:
            return None
        # candidates on rings around the goal, nearest first; one per direction is tried
        rho = scenario.goal_tol * np.array([0.25, 0.5, 0.75, 0.95])
        ang = np.linspace(0.0, 2 * math.pi, 16, endpoint=False)
        cand = scenario.goal + (rho[:, None, None] * np.stack([np.cos(ang), np.sin(ang)], -1)[None])
        ok = in_bounds(cand.reshape(-1, 2), scenario.bounds).reshape(cand.shape[:2])
        ok &= (min_signed_distance(cand.reshape(-1, 2), rects) >= r * (1 + 1e-6)).reshape(cand.shape[:2])
        best = None
        for k in range(len(ang)):
            hit = np.flatnonzero(ok[:, k])
            if len(hit):
                rt = shortest_path(scenario.start, cand[hit[0], k], rects, scenario.bounds, r)
                if rt is not None and (best is None or rt.length < best.length):
                    best = rt
        return best

    return scenario.cached("goal_region_route", make)


def path_problem(scenario) -> str:
    """Why the disc has no collision-free path from the start into the goal region
    ('' when it has one): a start outside the workspace or within r_body of a
    rectangle, a goal outside the workspace, or no path (`goal_region_route`)."""
    r, rects = scenario.body_radius, scenario.obstacles
    for name, p in (("start", scenario.start), ("goal", scenario.goal)):
        if not in_bounds(p, scenario.bounds)[0]:
            return f"the {name} ({p[0]:g}, {p[1]:g}) lies outside the workspace {tuple(scenario.bounds)}"
    if len(rects):
        d = signed_distance(scenario.start[None], rects)[0]
        if d.min() < r:
            return (f"the start is {max(float(d.min()), 0.0):.3g} m from rectangle {int(np.argmin(d))}, "
                    f"closer than the body radius {r:g}")
    if goal_region_route(scenario) is None:
        return f"no collision-free path for the disc (radius {r:g}) from the start into the goal region"
    return ""


# ---------------------------------------------------------------- polyline helpers
def arc_lengths(points: np.ndarray) -> np.ndarray:
    """Cumulative arc length (K,) along a polyline, starting at 0."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def point_at(points: np.ndarray, s: np.ndarray | float, cum: np.ndarray | None = None) -> np.ndarray:
    """Point(s) at arc length s along the polyline (clamped to its ends)."""
    cum = arc_lengths(points) if cum is None else cum
    s = np.clip(np.asarray(s, dtype=float), 0.0, cum[-1])
    x = np.interp(s, cum, points[:, 0])
    y = np.interp(s, cum, points[:, 1])
    return np.stack([x, y], axis=-1)


def resample(points: np.ndarray, spacing: float) -> np.ndarray:
    """The polyline resampled at (at most) `spacing` metres, ends kept."""
    cum = arc_lengths(points)
    n = max(2, int(math.ceil(cum[-1] / spacing)) + 1)
    return point_at(points, np.linspace(0.0, cum[-1], n), cum)


def project(points: np.ndarray, x: np.ndarray, cum: np.ndarray | None = None) -> float:
    """Arc length of the polyline point closest to x."""
    cum = arc_lengths(points) if cum is None else cum
    a, b = points[:-1], points[1:]
    ab = b - a
    den = np.maximum((ab * ab).sum(axis=1), 1e-18)
    t = np.clip(((x - a) * ab).sum(axis=1) / den, 0.0, 1.0)
    proj = a + t[:, None] * ab
    i = int(np.argmin(np.linalg.norm(proj - x, axis=1)))
    return float(cum[i] + t[i] * math.sqrt(den[i]))


def project_window(points: np.ndarray, cum: np.ndarray, x: np.ndarray, s_prev: float,
                   back: float, ahead: float) -> tuple[float, float]:
    """(arc length, distance) of the route point closest to x with arc length in
    [s_prev − back, s_prev + ahead]: a windowed projection, so a route that
    folds back near itself is not skipped ahead.  Each segment's candidate is
    kept inside that segment (a window edge beyond it must not drag it out)."""
    lo, hi = s_prev - back, s_prev + ahead
    n = len(points) - 1  # segments
    i0 = min(max(int(np.searchsorted(cum, lo, side="right")) - 1, 0), n - 1)  # a window past the end: the last one
    i1 = max(min(int(np.searchsorted(cum, hi, side="left")) + 1, n), i0 + 1)
    a, b, c0 = points[i0:i1], points[i0 + 1:i1 + 1], cum[i0:i1]
    ab = b - a
    seg = np.maximum(np.sqrt((ab * ab).sum(axis=1)), 1e-12)
    s = np.clip(c0 + ((x - a) * ab).sum(axis=1) / seg, np.maximum(c0, lo), np.minimum(c0 + seg, hi))
    s = np.maximum(s, c0)
    proj = a + ((s - c0) / seg)[:, None] * ab
    d = np.hypot(proj[:, 0] - x[0], proj[:, 1] - x[1])
    i = int(np.argmin(d))
    return float(s[i]), float(d[i])


class RouteProgress:
    """Arc length along a route of a moving point, tracked so that a route
    folding back on itself is not skipped ahead: a window of 1 m back / 3 m
    ahead, widened to the whole forward route when the point is more than
    ``REPROJECT_DISTANCE`` from the window (S1 took another way round)."""

    def __init__(self, points: np.ndarray, s0: float = 0.0) -> None:
        self.points = np.asarray(points, dtype=float).reshape(-1, 2)
        if len(self.points) < 2:
            self.points = np.vstack([self.points, self.points[-1:]])
        self.cum = arc_lengths(self.points)
        self.s = float(s0)

    def at(self, s0: float) -> "RouteProgress":
        """A fresh tracker on the same route from arc length s0 (the arrays are shared)."""
        t = RouteProgress.__new__(RouteProgress)
        t.points, t.cum, t.s = self.points, self.cum, float(s0)
        return t

    @property
    def length(self) -> float:
        return float(self.cum[-1])

    def update(self, x) -> float:
        x = np.asarray(x, dtype=float)
        s, d = project_window(self.points, self.cum, x, self.s, 1.0, 3.0)
        if d > REPROJECT_DISTANCE:
            s2, d2 = project_window(self.points, self.cum, x, self.s, 1.0, math.inf)
            if d2 < d:
                s = s2
        self.s = s
        return s

    def along(self, states: np.ndarray) -> np.ndarray:
        """The tracked arc length at every state (advances the tracker)."""
        return np.array([self.update(x) for x in np.asarray(states, dtype=float).reshape(-1, 2)])

    def point(self, s: float) -> np.ndarray:
        return point_at(self.points, float(s), self.cum)
