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
import math

import numpy as np

from .geometry import (Bounds, as_rects, in_bounds, min_signed_distance, points_clear_of_rects,
                       segment_rect_distance, signed_distance)
from .native import project_window as _project_window
from .visgraph import ARC_STEP, SegmentClearance, lazy_astar

REPROJECT_DISTANCE = 1.0  # m: farther than this from the local window, project onto the whole forward route


@dataclass(frozen=True)
class Route:
    points: np.ndarray  # (K, 2) polyline, start to goal
    length: float
    clearance: float


_N_INNER = int(round((math.pi / 2) / ARC_STEP))
_OFFS = np.concatenate([[0.0], ARC_STEP * (np.arange(_N_INNER) + 0.5), [math.pi / 2]])
# each corner's (x, y) columns and the start angle of its exterior quarter
_CORNERS = [((0, 1), math.pi), ((2, 1), 1.5 * math.pi), ((2, 3), 0.0), ((0, 3), 0.5 * math.pi)]
_UNITS = np.stack([np.stack([np.cos(a0 + _OFFS), np.sin(a0 + _OFFS)], axis=-1) for _, a0 in _CORNERS])  # (4, K, 2)
_CORNER_COLS = np.array([cols for cols, _ in _CORNERS])  # (4, 2)


def _corner_nodes(rects: np.ndarray, clearance: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices of a polygon circumscribing the rounded exterior quarter of every
    rectangle corner, and their unit radial directions (from the corner), corner
    by corner (all rectangles' first corner, then their second, ...).

    The polygon's edges touch the circle of radius c at 0°, 15°, …, 90° of the
    quarter: its inner vertices lie at 7.5° + 15°·k and radius c/cos 7.5°, its two
    end vertices at 0° and 90° and radius c, i.e. on the lines offset by c from
    the rectangle's sides.  End vertices at radius c (not c/cos 7.5°) keep
    corridors of width just above 2c passable: nodes pushed out to c/cos 7.5°
    would sit closer than c to a neighbour across such a corridor and be dropped.
    """
    if len(rects) == 0:
        return np.zeros((0, 2)), np.zeros((0, 2))
    grow = 1 + 1e-6  # a hair outside, so that every polygon edge keeps clearance c exactly
    R = clearance / math.cos(ARC_STEP / 2) * grow + 1e-9
    r_end = clearance * grow + 1e-9
    radii = np.concatenate([[r_end], np.full(_N_INNER, R), [r_end]])
    corners = rects[:, _CORNER_COLS]  # (M, 4, 2)
    pts = corners.transpose(1, 0, 2)[:, :, None, :] + (radii[:, None] * _UNITS)[:, None]  # (4, M, K, 2)
    rad = np.broadcast_to(_UNITS[:, None], pts.shape)
    return pts.reshape(-1, 2), rad.reshape(-1, 2)


def shortest_path(
    start: np.ndarray, goal: np.ndarray, rects: np.ndarray, bounds: Bounds, clearance: float
) -> Route | None:
    """Shortest polyline from start to goal keeping `clearance` from every rectangle
    and staying in the workspace; None when start or goal is blocked or no path exists."""
    rects = as_rects(rects)
    s, g = np.asarray(start, float), np.asarray(goal, float)
    ends = np.stack([s, g])
    if not in_bounds(ends, bounds).all():
        return None
    # every node lies within 1.01 c of a rectangle: one scale for the straight test and the search
    clear = SegmentClearance(rects, clearance, float(np.abs(ends).max()) + 2.0 * clearance)
    (sx, sy), (gx, gy) = ends.tolist()
    if not (clear.point_clear(sx, sy) and clear.point_clear(gx, gy)):
        return None
    if clear(sx, sy, gx, gy):
        return Route(ends, float(np.linalg.norm(g - s)), clearance)
    nodes, radial = _corner_nodes(rects, clearance)
    keep = in_bounds(nodes, bounds) & points_clear_of_rects(nodes, rects, clearance)
    pts = np.concatenate([ends, nodes[keep]])
    rad = np.concatenate([np.zeros((2, 2)), radial[keep]])
    idx = lazy_astar(pts, rad, clear)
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
    kept inside that segment (a window edge beyond it must not drag it out).
    Compiled (``_routecore.c``): segment by segment in scalar code, the IEEE operations
    of the vectorised form (clip as max-then-min, libm's hypot, which np.hypot is, for
    the distances of the nearest candidates), tested equal to it bit for bit."""
    pts = np.asarray(points, dtype=float)
    return _project_window(*_route_arrays(pts, cum), float(x[0]), float(x[1]), float(s_prev), float(back),
                           float(ahead))


def _route_arrays(points: np.ndarray, cum: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The route's x, y and arc lengths as contiguous float64 arrays (``_project_window``'s input)."""
    pts = np.asarray(points, dtype=float)
    return (np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]),
            np.ascontiguousarray(cum, dtype=float))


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
        self._arrays = _route_arrays(self.points, self.cum)
        self.s = float(s0)

    def at(self, s0: float) -> "RouteProgress":
        """A fresh tracker on the same route from arc length s0 (the arrays are shared)."""
        t = RouteProgress.__new__(RouteProgress)
        t.points, t.cum, t._arrays, t.s = self.points, self.cum, self._arrays, float(s0)
        return t

    @property
    def length(self) -> float:
        return float(self.cum[-1])

    def update(self, x) -> float:
        x0, x1 = float(x[0]), float(x[1])
        s, d = _project_window(*self._arrays, x0, x1, self.s, 1.0, 3.0)
        if d > REPROJECT_DISTANCE:
            s2, d2 = _project_window(*self._arrays, x0, x1, self.s, 1.0, math.inf)
            if d2 < d:
                s = s2
        self.s = s
        return s

    def along(self, states: np.ndarray) -> np.ndarray:
        """The tracked arc length at every state (advances the tracker)."""
        return np.array([self.update(x) for x in np.asarray(states, dtype=float).reshape(-1, 2)])

    def point(self, s: float) -> np.ndarray:
        return point_at(self.points, float(s), self.cum)
