"""Tests of dualmp.geometry against brute force: signed distances, exact
segment–rectangle distances, swept-disc checks and occupancy grids."""
from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from dualmp.geometry import (
    as_rects, count_collisions, disc_path_collision_free, grid_centers, in_bounds, inflate,
    min_signed_distance, occupancy_grid, path_clearance, rect_area, segment_rect_distance,
    segment_rect_pair_distance, segments_clear_of_rects, signed_distance,
)

PROP = settings(max_examples=60, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])
FEW = settings(max_examples=25, deadline=None, derandomize=True,
               suppress_health_check=[HealthCheck.too_slow])

coord = st.floats(-8.0, 8.0, allow_nan=False, allow_infinity=False)


@st.composite
def rects(draw, lo=-6.0, hi=6.0, smin=0.1, smax=4.0):
    x1 = draw(st.floats(lo, hi))
    y1 = draw(st.floats(lo, hi))
    w = draw(st.floats(smin, smax))
    h = draw(st.floats(smin, smax))
    return np.array([x1, y1, x1 + w, y1 + h])


points = st.tuples(coord, coord).map(np.array)


# ---------------------------------------------------------------- brute-force references
def point_rect_dist(p: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Exact unsigned distance from points (..., 2) to the closed rectangle r (0 inside)."""
    dx = np.maximum.reduce([r[0] - p[..., 0], np.zeros(p.shape[:-1]), p[..., 0] - r[2]])
    dy = np.maximum.reduce([r[1] - p[..., 1], np.zeros(p.shape[:-1]), p[..., 1] - r[3]])
    return np.hypot(dx, dy)


def boundary_samples(r: np.ndarray, per_side: int = 800) -> np.ndarray:
    t = np.linspace(0.0, 1.0, per_side + 1)
    x1, y1, x2, y2 = r
    sides = [
        np.column_stack([x1 + t * (x2 - x1), np.full_like(t, y1)]),
        np.column_stack([np.full_like(t, x2), y1 + t * (y2 - y1)]),
        np.column_stack([x1 + t * (x2 - x1), np.full_like(t, y2)]),
        np.column_stack([np.full_like(t, x1), y1 + t * (y2 - y1)]),
    ]
    return np.vstack(sides)


def segment_samples(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)
    return a + t[:, None] * (b - a)


def seg_rect_dist_convex_search(a: np.ndarray, b: np.ndarray, r: np.ndarray) -> float:
    """Distance segment–rectangle by golden-section search: t ↦ dist(a + t(b−a), r) is convex."""
    f = lambda t: float(point_rect_dist(a + t * (b - a), r))  # noqa: E731
    lo, hi = 0.0, 1.0
    g = (math.sqrt(5) - 1) / 2
    c, d = hi - g * (hi - lo), lo + g * (hi - lo)
    fc, fd = f(c), f(d)
    for _ in range(80):
        if fc < fd:
            hi, d, fd = d, c, fc
            c = hi - g * (hi - lo)
            fc = f(c)
        else:
            lo, c, fc = c, d, fd
            d = lo + g * (hi - lo)
            fd = f(d)
    return min(fc, fd, f(0.0), f(1.0))


# ---------------------------------------------------------------- signed distance
@PROP
@given(r=rects(), p=points)
def test_signed_distance_vs_boundary_sampling(r, p):
    sd = float(signed_distance(p[None], r[None])[0, 0])
    bs = boundary_samples(r)
    spacing = max(r[2] - r[0], r[3] - r[1]) / 800
    dmin = float(np.linalg.norm(bs - p, axis=1).min())
    # |sd| is the distance to the boundary: samples over-estimate by at most half a spacing
    assert abs(sd) <= dmin + 1e-12
    assert abs(sd) >= dmin - 0.5 * spacing - 1e-12
    inside = r[0] < p[0] < r[2] and r[1] < p[1] < r[3]
    to_sides = min(abs(p[0] - r[0]), abs(r[2] - p[0]), abs(p[1] - r[1]), abs(r[3] - p[1]))
    if to_sides > 1e-9:  # sign of points not within rounding of the boundary
        assert (sd < 0) == inside
    if not inside:
        assert math.isclose(sd, float(point_rect_dist(p, r)), rel_tol=0, abs_tol=1e-12)
    else:  # inside: minus the distance to the nearest side
        assert math.isclose(sd, -min(p[0] - r[0], r[2] - p[0], p[1] - r[1], r[3] - p[1]),
                            rel_tol=0, abs_tol=1e-12)


def test_signed_distance_values_and_shapes():
    r = np.array([[0.0, 0.0, 2.0, 1.0], [5.0, 5.0, 6.0, 6.0]])
    p = np.array([[1.0, 0.5], [3.0, 0.5], [3.0, 4.0], [2.0, 1.0], [1.0, 0.9]])
    sd = signed_distance(p, r)
    assert sd.shape == (5, 2)
    np.testing.assert_allclose(sd[:, 0], [-0.5, 1.0, math.sqrt(10.0), 0.0, -0.1], atol=1e-12)
    np.testing.assert_allclose(sd[2, 1], math.hypot(2.0, 1.0), atol=1e-12)
    np.testing.assert_allclose(min_signed_distance(p, r), sd.min(axis=1))
    assert np.all(np.isinf(min_signed_distance(p, np.zeros((0, 4)))))


def test_inflate_is_a_box_and_area():
    r = as_rects([1.0, 2.0, 3.0, 5.0])
    np.testing.assert_allclose(inflate(r, 0.5), [[0.5, 1.5, 3.5, 5.5]])
    np.testing.assert_allclose(rect_area(r), [6.0])
    # the corner of the inflated box lies outside the rounded Minkowski sum
    corner = np.array([[0.5, 1.5]])
    assert signed_distance(corner, r)[0, 0] > 0.5 + 0.2


# ---------------------------------------------------------------- segment–rectangle distance
@PROP
@given(r=rects(), a=points, b=points)
def test_segment_rect_distance_vs_brute_force(r, a, b):
    d = float(segment_rect_distance(a[None], b[None], r[None])[0, 0])
    n = 2001
    L = float(np.linalg.norm(b - a))
    sampled = float(point_rect_dist(segment_samples(a, b, n), r).min())
    assert d >= 0.0
    assert d <= sampled + 1e-12  # every sample is a point of the segment
    assert d >= sampled - 0.5 * L / (n - 1) - 1e-12  # the closest point is near a sample
    if sampled == 0.0:
        assert d == 0.0
    # exact against a convex one-dimensional minimisation
    assert math.isclose(d, seg_rect_dist_convex_search(a, b, r), rel_tol=0, abs_tol=1e-7)


@PROP
@given(r=rects(), fx=st.floats(0.01, 0.99), fy=st.floats(0.01, 0.99),
       ang=st.floats(0, 2 * math.pi), s1=st.floats(0.0, 8.0), s2=st.floats(0.0, 8.0))
def test_segments_through_a_rectangle_give_zero(r, fx, fy, ang, s1, s2):
    """Any segment through an interior point, including ones with both ends outside."""
    c = np.array([r[0] + fx * (r[2] - r[0]), r[1] + fy * (r[3] - r[1])])
    u = np.array([math.cos(ang), math.sin(ang)])
    a, b = c - s1 * u, c + s2 * u
    assert segment_rect_distance(a[None], b[None], r[None])[0, 0] == 0.0
    assert path_clearance(np.stack([a, b]), r[None])[0] == 0.0


def test_segment_rect_distance_shapes_and_cases():
    r = np.array([[0.0, 0.0, 1.0, 1.0], [3.0, 0.0, 4.0, 1.0]])
    a = np.array([[-1.0, 2.0], [-1.0, 0.5], [1.5, -1.0], [0.5, 0.5]])
    b = np.array([[2.0, 2.0], [5.0, 0.5], [1.5, 3.0], [0.5, 0.5]])
    d = segment_rect_distance(a, b, r)
    assert d.shape == (4, 2)
    # horizontal line above both boxes
    np.testing.assert_allclose(d[0], [1.0, math.hypot(1.0, 1.0)], atol=1e-12)
    # crossing both boxes, endpoints outside
    np.testing.assert_allclose(d[1], [0.0, 0.0], atol=0)
    # vertical line between the boxes
    np.testing.assert_allclose(d[2], [0.5, 1.5], atol=1e-12)
    # degenerate segment inside the first box
    np.testing.assert_allclose(d[3], [0.0, math.hypot(2.5, 0.0)], atol=1e-12)
    assert segment_rect_distance(a, b, np.zeros((0, 4))).shape == (4, 0)


def test_touching_segment_is_zero():
    r = np.array([[0.0, 0.0, 1.0, 1.0]])
    # along the top side, and through a corner only
    assert segment_rect_distance([[-1.0, 1.0]], [[2.0, 1.0]], r)[0, 0] == 0.0
    assert segment_rect_distance([[0.0, 2.0]], [[2.0, 0.0]], r)[0, 0] == 0.0
    assert segment_rect_distance([[0.0, 2.1]], [[2.1, 0.0]], r)[0, 0] > 0.0


# ---------------------------------------------------------------- fast clearance test
def exact_clear(a, b, R, c):
    """The reference: exact distances, then the threshold."""
    return segment_rect_distance(a, b, R).min(axis=1) >= c


@st.composite
def clearance_cases(draw):
    """Rectangles, a clearance and segments, most of them on the boundary of the
    test: tangent to a rounded (inflated) rectangle, ending on it, running along
    a side at exactly the clearance, or whose bounding box lies beyond a side by
    exactly the clearance (plus the fast test's margin, or an ulp either way)."""
    R = np.array(draw(st.lists(rects(), min_size=1, max_size=5)))
    c = draw(st.sampled_from([0.0, 0.1, 0.25, 0.45, 1.0, 2.5]))
    A, B = [], []
    for _ in range(draw(st.integers(1, 10))):
        x1, y1, x2, y2 = R[draw(st.integers(0, len(R) - 1))]
        kind = draw(st.sampled_from(["free", "corner", "side", "end", "gap"]))
        t = draw(st.floats(-3.0, 3.0))
        s = draw(st.floats(-3.0, 3.0))
        if kind == "free":
            a, b = np.array([draw(coord), draw(coord)]), np.array([draw(coord), draw(coord)])
        elif kind == "corner":  # tangent to the quarter circle of radius c around a corner
            k = draw(st.integers(0, 3))
            cx, cy = (x1, x2, x2, x1)[k], (y1, y1, y2, y2)[k]
            th = (math.pi, 1.5 * math.pi, 0.0, 0.5 * math.pi)[k] + draw(st.floats(0.0, math.pi / 2))
            n = np.array([math.cos(th), math.sin(th)])
            p0 = np.array([cx, cy]) + c * n
            a, b = p0 + t * np.array([-n[1], n[0]]), p0 + s * np.array([-n[1], n[0]])
        elif kind == "side":  # along the top side, at exactly the clearance
            a, b = np.array([x1 + t, y2 + c]), np.array([x2 + s, y2 + c])
        elif kind == "end":  # ends at the clearance from the right side
            a = np.array([x2 + c, draw(st.floats(y1, y2))])
            b = a + np.array([abs(t) + 0.1, s])
        else:  # a vertical segment right of the box, at the edge of the fast test
            scale = float(np.abs(R).max())
            off = draw(st.sampled_from([0.0, 1e-9 * (1 + scale), 2e-9 * (1 + scale), 1e-12, 1e-7]))
            x = x2 + c + off
            x = draw(st.sampled_from([x, np.nextafter(x, -np.inf), np.nextafter(x, np.inf)]))
            a, b = np.array([x, y1 + t]), np.array([x, y2 + s])
        if draw(st.booleans()):
            a, b = b, a
        A.append(a)
        B.append(b)
    A, B = np.array(A, dtype=float), np.array(B, dtype=float)
    if draw(st.booleans()):  # the clearance equal to one of the computed distances
        D = segment_rect_distance(A, B, R)
        c = float(D.flat[draw(st.integers(0, D.size - 1))])
    return A, B, R, c


@PROP
@given(case=clearance_cases())
def test_segments_clear_of_rects_equals_exact(case):
    A, B, R, c = case
    np.testing.assert_array_equal(segments_clear_of_rects(A, B, R, c), exact_clear(A, B, R, c))
    # and the pairwise distances are those of the full table, bit for bit
    I, J = np.meshgrid(np.arange(len(A)), np.arange(len(R)), indexing="ij")
    P = segment_rect_pair_distance(A[I.ravel()], B[I.ravel()], R[J.ravel()]).reshape(I.shape)
    np.testing.assert_array_equal(P, segment_rect_distance(A, B, R))


def test_segments_clear_of_rects_on_the_boundary():
    r = np.array([[0.0, 0.0, 1.0, 1.0], [5.0, 5.0, 6.0, 7.0]])
    c = 0.5
    a = np.array([[-1.0, 1.5], [1.5, -1.0], [0.0, 1.6], [-2.0, 0.5], [0.5, 0.5], [3.0, 3.0]])
    b = np.array([[2.0, 1.5], [1.5, 2.0], [3.0, 1.6], [-0.5, 0.5], [0.5, 0.5], [3.0, 3.0]])
    d = segment_rect_distance(a, b, r).min(axis=1)
    np.testing.assert_array_equal(d[:2], [0.5, 0.5])  # exactly at the clearance: clear
    got = segments_clear_of_rects(a, b, r, c)
    np.testing.assert_array_equal(got, d >= c)
    np.testing.assert_array_equal(got, [True, True, True, True, False, True])
    # an ulp closer is not clear
    y = np.nextafter(1.5, 0.0)
    near = segments_clear_of_rects([[-1.0, y]], [[2.0, y]], r, c)
    assert not near[0] and not exact_clear(np.array([[-1.0, y]]), np.array([[2.0, y]]), r, c)[0]
    for cc in (np.nextafter(c, 0.0), c, np.nextafter(c, 1.0)):
        np.testing.assert_array_equal(segments_clear_of_rects(a, b, r, cc), exact_clear(a, b, r, cc))
    # a segment beyond the side by more than c in floating point, yet at computed
    # distance < c: a pre-test without a rounding margin would call it clear
    x1, x2, c, x = -48.34723644714709, -32.06315868706167, 0.1, -31.96315868706167
    r1, a1, b1 = np.array([[x1, 0.0, x2, 1.0]]), np.array([[x, 0.2]]), np.array([[x, 0.8]])
    assert x - x2 > c and segment_rect_distance(a1, b1, r1)[0, 0] < c
    assert not segments_clear_of_rects(a1, b1, r1, c)[0]
    # no rectangles or no segments
    assert segments_clear_of_rects(a, b, np.zeros((0, 4)), c).all()
    assert segments_clear_of_rects(a[:0], b[:0], r, c).shape == (0,)


def test_segments_clear_of_rects_non_finite_inputs():
    r = np.array([[0.0, 0.0, 1.0, 1.0]])
    a = np.array([[np.nan, 3.0], [np.inf, 3.0], [3.0, 3.0]])
    b = np.array([[3.0, 3.0], [4.0, 3.0], [4.0, 3.0]])
    with np.errstate(invalid="ignore"):
        for c in (0.5, np.inf, np.nan):
            np.testing.assert_array_equal(segments_clear_of_rects(a, b, r, c), exact_clear(a, b, r, c))


# ---------------------------------------------------------------- grazing a corner
def test_path_clearance_detects_corner_grazing_between_clear_samples():
    box = np.array([[2.57, 1.0, 4.0, 2.43]])
    pts = np.array([[3.0, 3.0], [2.0, 2.0]])
    assert (min_signed_distance(pts, box) >= 0.57 - 1e-12).all()
    c = path_clearance(pts, box)
    np.testing.assert_allclose(c, [0.14 / math.sqrt(2)], atol=1e-12)
    assert not disc_path_collision_free(pts, box, 0.25)
    assert count_collisions(pts, box, 0.25) == 1


@PROP
@given(r=rects(smin=0.5), corner=st.integers(0, 3), gap=st.floats(0.0, 0.2),
       half=st.floats(0.6, 3.0), rel=st.floats(-0.3, 0.3))
def test_corner_grazing_property(r, corner, gap, half, rel):
    """A segment passing a corner at distance `gap` along its diagonal tangent:
    the endpoints stay far from the box, the exact clearance is `gap`."""
    cx = r[2] if corner in (1, 2) else r[0]
    cy = r[3] if corner in (2, 3) else r[1]
    out = np.array([1.0 if corner in (1, 2) else -1.0, 1.0 if corner in (2, 3) else -1.0]) / math.sqrt(2)
    tan = np.array([-out[1], out[0]])  # along the supporting line at 45°
    p0 = np.array([cx, cy]) + gap * out
    a = p0 + (-half + rel) * tan
    b = p0 + (half + rel) * tan
    ends = np.stack([a, b])
    assert (min_signed_distance(ends, r[None]) >= 0.3 * half).all()
    c = float(path_clearance(ends, r[None])[0])
    assert math.isclose(c, gap, rel_tol=0, abs_tol=1e-9)
    radius = gap + 0.05
    assert not disc_path_collision_free(ends, r[None], radius)
    assert count_collisions(ends, r[None], radius) == 1
    assert disc_path_collision_free(ends, r[None], gap - 1e-6) == (gap - 1e-6 <= c)


# ---------------------------------------------------------------- polylines
@FEW
@given(boxes=st.lists(rects(), min_size=0, max_size=4),
       poly=st.lists(points, min_size=1, max_size=7),
       radius=st.floats(0.0, 1.0))
def test_clearance_collision_count_consistent(boxes, poly, radius):
    R = np.array(boxes).reshape(-1, 4)
    P = np.array(poly)
    c = path_clearance(P, R)
    assert c.shape == (max(1, len(P) - 1),)
    if len(R) == 0:
        assert np.all(np.isinf(c))
    segs = [(P[i], P[i + 1]) for i in range(len(P) - 1)] or [(P[0], P[0])]
    brute = np.array([min([seg_rect_dist_convex_search(a, b, r) for r in R], default=np.inf) for a, b in segs])
    np.testing.assert_allclose(c, brute, rtol=0, atol=1e-7)
    free = disc_path_collision_free(P, R, radius)
    n = count_collisions(P, R, radius)
    assert free == (n == 0)
    near = np.abs(brute - radius) < 1e-6
    assert n == int(np.sum(c < radius))
    if not near.any():
        assert n == int(np.sum(brute < radius))
    # bounds: a vertex outside the workspace makes the path not free
    bounds = (-5.0, 5.0, -5.0, 5.0)
    vin = in_bounds(P, bounds).all()
    assert disc_path_collision_free(P, R, radius, bounds) == (free and vin)


def test_path_clearance_single_point_and_empty():
    r = np.array([[0.0, 0.0, 1.0, 1.0]])
    np.testing.assert_allclose(path_clearance(np.array([[3.0, 1.0]]), r), [2.0])
    np.testing.assert_allclose(path_clearance(np.array([[0.5, 0.5]]), r), [0.0])
    assert np.isinf(path_clearance(np.array([[0.0, 0.0], [1.0, 1.0]]), np.zeros((0, 4)))).all()
    assert disc_path_collision_free(np.array([[0.0, 0.0], [1.0, 1.0]]), np.zeros((0, 4)), 0.25)


# ---------------------------------------------------------------- bounds
def test_in_bounds_closed():
    b = (-10.0, 10.0, -5.0, 5.0)
    p = np.array([[0, 0], [10, 5], [-10, -5], [10.000001, 0], [0, -5.000001], [-10, 5], [11, 6]], float)
    np.testing.assert_array_equal(in_bounds(p, b), [True, True, True, False, False, True, False])
    assert in_bounds(np.array([1.0, 2.0]), b).shape == (1,)


@PROP
@given(p=points, xmin=st.floats(-6, 0), ymin=st.floats(-6, 0), w=st.floats(0.1, 8), h=st.floats(0.1, 8))
def test_in_bounds_property(p, xmin, ymin, w, h):
    b = (xmin, xmin + w, ymin, ymin + h)
    expect = (b[0] <= p[0] <= b[1]) and (b[2] <= p[1] <= b[3])
    assert bool(in_bounds(p, b)[0]) == expect


# ---------------------------------------------------------------- occupancy grids
def test_grid_centers():
    xs, ys = grid_centers((-10, 10, -5, 5), 0.5)
    assert len(xs) == 40 and len(ys) == 20
    np.testing.assert_allclose(xs[:2], [-9.75, -9.25])
    np.testing.assert_allclose(ys[-1], 4.75)


@FEW
@given(boxes=st.lists(rects(lo=-9, hi=7), min_size=0, max_size=5),
       res=st.sampled_from([0.25, 0.4, 0.5, 0.7]), infl=st.floats(0.0, 1.0))
def test_occupancy_grid_vs_brute_force(boxes, res, infl):
    bounds = (-10.0, 10.0, -8.0, 8.0)
    R = np.array(boxes).reshape(-1, 4)
    g = occupancy_grid(R, bounds, res, infl)
    nx, ny = int(round(20.0 / res)), int(round(16.0 / res))
    assert g.shape == (ny, nx) and g.dtype == bool
    # independent cell centres, row j = y index, column i = x index
    cx = -10.0 + (np.arange(nx) + 0.5) * 20.0 / nx
    cy = -8.0 + (np.arange(ny) + 0.5) * 16.0 / ny
    for j in range(ny):
        p = np.column_stack([cx, np.full(nx, cy[j])])
        d = np.min([point_rect_dist(p, r) for r in R], axis=0) if len(R) else np.full(nx, np.inf)
        clear_cut = np.abs(d - infl) > 1e-9  # away from the rounded boundary
        np.testing.assert_array_equal(g[j][clear_cut], (d <= infl)[clear_cut])


def test_occupancy_grid_rounded_not_box():
    r = np.array([[0.0, 0.0, 1.0, 1.0]])
    # resolution 0.1 on [-1, 2]²: centre (-0.45, -0.45) is 0.636 from the corner
    g = occupancy_grid(r, (-1.0, 2.0, -1.0, 2.0), 0.1, inflation=0.6)
    xs, ys = grid_centers((-1.0, 2.0, -1.0, 2.0), 0.1)
    i = int(np.argmin(np.abs(xs + 0.45)))
    j = int(np.argmin(np.abs(ys + 0.45)))
    assert not g[j, i]  # inside the inflated box, outside the rounded sum
    k = int(np.argmin(np.abs(xs - 0.55)))
    assert g[j, k]  # (0.55, -0.45) is 0.45 below the bottom side
    assert g[int(np.argmin(np.abs(ys - 0.55))), i]
    assert not occupancy_grid(np.zeros((0, 4)), (-1.0, 2.0, -1.0, 2.0), 0.1, 0.6).any()
