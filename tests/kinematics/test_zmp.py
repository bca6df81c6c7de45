"""ZMP and support polygon (kinematics/zmp.py).

References: the closed form of Eq. 4.5 for a sinusoidal COM, the ZMP definition (zero
horizontal moment of gravity + inertia forces about the point, Eq. 4.2), statics of a point
mass, analytic distances to squares/rectangles, a gift-wrapping hull written here, and a
dense sampling of polygon boundaries.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitdeck.kinematics import _kernels
from gaitdeck.kinematics.zmp import GRAVITY, zmp_from_wrench, zmp_lipm

from .references import convex_hull, polygon_signed_distance, support_margin, zmp_multimass

UNIT_SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def repeated(corners):
    """(1, 8, 2): a single sole given as its 4 corners twice."""
    return np.concatenate([corners, corners])[None]


def shoelace(poly):
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)


def gift_wrap(points):
    """Jarvis march (independent of the package's monotone chain): CCW hull vertices, no collinear points."""
    pts = np.unique(points, axis=0)
    start = int(np.lexsort((pts[:, 1], pts[:, 0]))[0])
    hull = [start]
    while True:
        cur = hull[-1]
        cand = (cur + 1) % len(pts)
        for j in range(len(pts)):
            a, b = pts[cand] - pts[cur], pts[j] - pts[cur]
            cr = a[0] * b[1] - a[1] * b[0]
            if cr < 0 or (cr == 0 and b @ b > a @ a):
                cand = j
        if cand == start:
            return pts[hull]
        hull.append(cand)


def brute_signed_distance(poly, query, samples=4000):
    """Inside: min distance to the edge lines; outside: min distance to densely sampled boundary points."""
    edges = np.roll(poly, -1, axis=0) - poly
    t = np.linspace(0, 1, samples)
    boundary = (poly[:, None] + t[None, :, None] * edges[:, None]).reshape(-1, 2)
    d = np.min(np.hypot(*(boundary[None] - query[:, None]).transpose(2, 0, 1)), axis=1)
    rel = query[:, None] - poly[None]
    cross = edges[None, :, 0] * rel[..., 1] - edges[None, :, 1] * rel[..., 0]
    inside = np.all(cross >= 0, axis=1)
    return np.where(inside, d, -d)


# --------------------------------------------------------------------------- ZMP formulas


def test_zmp_lipm_sinusoidal_com():
    """COM x = A sin(wt), y = B cos(2wt), z = z0: Eq. 4.5 gives x_zmp = A (1 + z0 w^2 / g) sin(wt), etc."""
    A, B, z0, w = 0.03, 0.05, 0.62, 2 * math.pi / 1.5
    t = np.linspace(0, 3, 301)
    com = np.stack([A * np.sin(w * t), B * np.cos(2 * w * t), np.full_like(t, z0)], 1)
    acc = np.stack([-A * w**2 * np.sin(w * t), -B * 4 * w**2 * np.cos(2 * w * t), np.zeros_like(t)], 1)
    zmp = zmp_lipm(com, acc)
    np.testing.assert_allclose(zmp[:, 0], A * (1 + z0 * w**2 / 9.81) * np.sin(w * t), atol=1e-15)
    np.testing.assert_allclose(zmp[:, 1], B * (1 + z0 * 4 * w**2 / 9.81) * np.cos(2 * w * t), atol=1e-15)
    assert GRAVITY == 9.81
    # another gravity (moon), same closed form
    np.testing.assert_allclose(zmp_lipm(com, acc, g=1.62)[:, 0], A * (1 + z0 * w**2 / 1.62) * np.sin(w * t),
                               atol=1e-14)


def test_zmp_lipm_from_finite_differences():
    """Eq. 4.5 with the acceleration of a sampled COM by central differences matches the closed form to O(h^2)."""
    A, z0, w = 0.04, 0.6, 2 * math.pi
    h = 1e-3
    t = np.arange(0, 1, h)
    x = A * np.sin(w * t)
    acc = np.zeros((len(t) - 2, 3))
    acc[:, 0] = (x[2:] - 2 * x[1:-1] + x[:-2]) / h**2
    com = np.stack([x[1:-1], np.zeros(len(t) - 2), np.full(len(t) - 2, z0)], 1)
    expected = A * (1 + z0 * w**2 / 9.81) * np.sin(w * t[1:-1])
    np.testing.assert_allclose(zmp_lipm(com, acc)[:, 0], expected, atol=1e-6)


def test_zmp_multimass_single_mass_equals_lipm(rng):
    """One mass with zdd = 0: Eq. 4.3 reduces to Eq. 4.5."""
    n = 100
    pos = rng.normal(size=(n, 1, 3))
    acc = rng.normal(size=(n, 1, 3))
    acc[..., 2] = 0.0
    np.testing.assert_allclose(zmp_multimass(pos, acc, np.array([2.5])), zmp_lipm(pos[:, 0], acc[:, 0]), atol=1e-14)


def test_zmp_multimass_has_zero_horizontal_moment(rng):
    """Several masses with vertical accelerations too: about the returned point on z = 0 the
    gravity + inertia forces have no horizontal moment (Eq. 4.2, the ZMP definition)."""
    n, b = 200, 7
    pos = rng.normal(size=(n, b, 3))
    acc = rng.normal(size=(n, b, 3))
    m = rng.uniform(0.1, 3.0, size=b)
    zmp = zmp_multimass(pos, acc, m)
    P = np.concatenate([zmp, np.zeros((n, 1))], axis=1)
    Gv = np.array([0, 0, -9.81])
    moment = np.einsum("b,nbi->ni", m, np.cross(pos - P[:, None], Gv - acc))
    np.testing.assert_allclose(moment[:, :2], 0.0, atol=1e-11)


def test_zmp_multimass_static_is_com_projection(rng):
    """No accelerations: the ZMP is the ground projection of the COM."""
    pos = rng.normal(size=(10, 5, 3))
    m = rng.uniform(0.5, 2, size=5)
    com = np.einsum("b,nbi->ni", m, pos) / m.sum()
    np.testing.assert_allclose(zmp_multimass(pos, np.zeros_like(pos), m), com[:, :2], atol=1e-14)


def test_zmp_from_wrench_static_point_mass(rng):
    """A point mass at rest: ground force (0, 0, m g), moment r x F about the origin -> ZMP = (x, y)."""
    r = rng.normal(size=(50, 3))
    m = 3.2
    F = np.tile([0.0, 0.0, m * 9.81], (50, 1))
    zmp = zmp_from_wrench(F, np.cross(r, F))
    np.testing.assert_allclose(zmp, r[:, :2], atol=1e-14)


def test_zmp_from_wrench_general_and_no_load(rng):
    """Random wrench: the moment about the returned point has no horizontal part; fz <= 0 gives NaN."""
    F = rng.normal(size=(50, 3))
    F[:, 2] = np.abs(F[:, 2]) + 0.1
    M = rng.normal(size=(50, 3))
    zmp = zmp_from_wrench(F, M)
    P = np.concatenate([zmp, np.zeros((50, 1))], axis=1)
    about_p = M - np.cross(P, F)
    np.testing.assert_allclose(about_p[:, :2], 0.0, atol=1e-12)
    F[:3, 2] = [0.0, -1.0, -0.0]
    out = zmp_from_wrench(F, M)
    assert np.isnan(out[:3]).all() and np.isfinite(out[3:]).all()


def test_zmp_from_wrench_matches_multimass_statics(rng):
    """Masses at rest: the wrench the ground must supply (sum m g, sum r x m g) gives the Eq. 4.3 ZMP."""
    pos = rng.normal(size=(5, 6, 3))
    m = rng.uniform(0.2, 2, size=6)
    W = m * 9.81
    F = np.zeros((5, 3))
    F[:, 2] = W.sum()
    M = np.einsum("b,nbi->ni", W, np.cross(pos, [0, 0, 1.0]))
    np.testing.assert_allclose(zmp_from_wrench(F, M), zmp_multimass(pos, np.zeros_like(pos), m), atol=1e-13)


# --------------------------------------------------------------------------- signed distance, analytic cases


@pytest.mark.parametrize("query, expected", [
    ((0.5, 0.5), 0.5),  # centre
    ((0.2, 0.5), 0.2),  # nearer the left edge
    ((1.3, 0.5), -0.3),  # 0.3 outside the right edge
    ((0.5, -0.25), -0.25),
    ((1.3, 1.4), -0.5),  # outside a corner: -(distance to (1, 1)) = -hypot(0.3, 0.4)
    ((-0.6, -0.8), -1.0),
    ((1.0, 0.5), 0.0),  # on an edge
])
def test_unit_square_margins(query, expected):
    """support_margin (single sole, corners repeated) and polygon_signed_distance on the unit square."""
    q = np.array([query])
    m, hull = support_margin(repeated(UNIT_SQUARE), np.array([True]), q)
    assert m[0] == pytest.approx(expected, abs=1e-12)
    assert polygon_signed_distance(UNIT_SQUARE, q)[0] == pytest.approx(expected, abs=1e-12)
    verts = hull[0][~np.isnan(hull[0, :, 0])]
    assert len(verts) == 4
    assert shoelace(verts) == pytest.approx(1.0, abs=1e-12)  # CCW, the whole square


def test_two_rectangles_side_by_side():
    """Soles [0, 1] x [0, 1] and [2, 3] x [0, 1]: the polygon is the hull [0, 3] x [0, 1]."""
    a = UNIT_SQUARE
    b = UNIT_SQUARE + [2.0, 0.0]
    pts = np.concatenate([a, b])[None]
    queries = np.array([[[1.5, 0.5]], [[1.5, 0.9]], [[1.5, 1.2]], [[3.3, 1.4]], [[-0.5, 0.5]], [[2.8, 0.5]]])
    expected = [0.5, 0.1, -0.2, -0.5, -0.5, 0.2]
    m, hull = support_margin(pts, np.array([True]), queries)
    assert m.shape == (6, 1)
    np.testing.assert_allclose(m[:, 0], expected, atol=1e-12)
    verts = hull[0][~np.isnan(hull[0, :, 0])]
    assert shoelace(verts) == pytest.approx(3.0, abs=1e-12)
    big = convex_hull(pts[0])
    assert len(big) == 4 and shoelace(big) == pytest.approx(3.0, abs=1e-12)
    np.testing.assert_allclose(polygon_signed_distance(big, queries[:, 0]), expected, atol=1e-12)


def test_no_foot_down_is_minus_infinity():
    """valid = False, or a NaN query, gives -inf."""
    pts = np.concatenate([repeated(UNIT_SQUARE), repeated(UNIT_SQUARE)])
    m, hull = support_margin(pts, np.array([False, True]), np.array([[0.5, 0.5], [np.nan, 0.5]]))
    assert m[0] == -np.inf and m[1] == -np.inf
    assert np.isnan(hull[0]).all()


def test_rotated_rectangles_against_brute_force(rng):
    """Random rotated soles (one or two): margins equal a dense-boundary brute force (to the sampling step)."""
    for _ in range(20):
        corners = []
        for _ in range(2):
            c, th = rng.uniform(-0.3, 0.3, 2), rng.uniform(-math.pi, math.pi)
            R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
            local = np.array([[0.12, 0.07], [-0.12, 0.07], [-0.12, -0.07], [0.12, -0.07]])
            corners.append(local @ R.T + c)
        q = rng.uniform(-0.6, 0.6, size=(40, 2))
        for pts in (np.concatenate(corners), np.concatenate([corners[0], corners[0]])):
            m, _ = support_margin(np.broadcast_to(pts, (40, 8, 2)).copy(), np.ones(40, bool), q)
            ref = brute_signed_distance(gift_wrap(pts), q)
            np.testing.assert_allclose(m, ref, atol=2e-4)


# --------------------------------------------------------------------------- convex hull


def test_convex_hull_random_points(rng):
    """Random clouds: the hull is CCW, strictly convex, made of input points, contains every point,
    and equals an independent gift-wrapping hull."""
    for n in (3, 5, 8, 20, 200):
        pts = rng.normal(size=(n, 2))
        hull = convex_hull(pts)
        assert shoelace(hull) > 0
        e = np.roll(hull, -1, axis=0) - hull
        turn = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
        assert np.all(turn > 0)  # every turn to the left
        rel = pts[:, None] - hull[None]
        cross = e[None, :, 0] * rel[..., 1] - e[None, :, 1] * rel[..., 0]
        assert np.all(cross >= -1e-11)  # every point on the left of every edge (hull points rounded to 1e-12)
        assert all(np.min(np.abs(pts - v).sum(axis=1)) < 1e-12 for v in hull)
        ref = gift_wrap(pts)
        assert len(ref) == len(hull)
        assert shoelace(hull) == pytest.approx(shoelace(ref), rel=1e-12)


def test_convex_hull_drops_collinear_and_duplicates():
    """Corners repeated and midpoints on edges are not hull vertices."""
    pts = np.concatenate([UNIT_SQUARE, UNIT_SQUARE, [[0.5, 0.0], [1.0, 0.5], [0.5, 0.5]]])
    hull = convex_hull(pts)
    assert len(hull) == 4
    assert shoelace(hull) == pytest.approx(1.0)


@settings(max_examples=40, deadline=None, derandomize=True, database=None)
@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=3, max_size=12, unique=True),
       st.tuples(st.floats(-2, 2), st.floats(-2, 2)))
def test_property_polygon_distance_vs_brute_force(points, query):
    """Hypothesis: polygon_signed_distance of the hull of any point set matches the brute force."""
    pts = np.array(points)
    hull = convex_hull(pts)
    if len(hull) < 3 or shoelace(hull) < 1e-3:
        return  # degenerate (collinear) sets have no interior
    q = np.array([query])
    got = polygon_signed_distance(hull, q)[0]
    ref = brute_signed_distance(hull, q)[0]
    assert got == pytest.approx(ref, abs=2e-3 * max(1.0, np.ptp(pts)))


# --------------------------------------------------------------------------- by phase


def _moving_feet_case(rng):
    """Two soles over 120 samples, phase by phase: both down pinned (0-20), right alone pinned
    (20-40), none (40-50), right alone sliding (50-70), both down with the left sliding and
    turning (70-90), left alone pinned (90-120)."""
    n = 120
    local = np.array([[0.14, 0.07], [-0.1, 0.07], [-0.1, -0.07], [0.14, -0.07]])
    pos = np.zeros((2, n, 2))
    pos[0, :, 1], pos[1, :, 1] = -0.08, 0.08
    yaw = np.zeros((2, n))
    pos[0, 50:70, 0] = np.linspace(0, 0.2, 20)  # right slides
    pos[0, 70:, 0] = 0.2
    pos[1, 70:90, 0] = np.linspace(0, 0.3, 20)  # left slides and turns
    yaw[1, 70:90] = np.linspace(0, 0.3, 20)
    pos[1, 90:, 0] = 0.3
    yaw[1, 90:] = 0.3
    corners = np.empty((2, n, 4, 2))
    for leg in range(2):
        c, s = np.cos(yaw[leg]), np.sin(yaw[leg])
        R = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (n, 2, 2)
        corners[leg] = np.einsum("nij,kj->nki", R, local) + pos[leg][:, None]
    contact = np.zeros((2, n), dtype=bool)
    contact[:, :20] = True
    contact[0, 20:40] = True
    contact[0, 50:70] = True
    contact[:, 70:90] = True
    contact[1, 90:] = True
    queries = rng.uniform(-0.2, 0.5, size=(3, n, 2))
    queries[1, 5] = np.nan  # in a pinned phase
    queries[2, 60] = np.nan  # in a sliding phase
    return corners, contact, queries


def test_compiled_support_margins_equal_per_sample(rng):
    """The compiled per-sample hull (_kernels.support_margins, what analyze uses) equals the numpy
    support_margin sample by sample (single soles as repeated corners), -inf with no foot down or
    a NaN query; the hulls cover the same area."""
    corners, contact, queries = _moving_feet_case(rng)
    n = contact.shape[1]
    margins, hull = np.empty((queries.shape[0], n)), np.empty((n, 8, 2))
    _kernels.support_margins(np.ascontiguousarray(corners), np.ascontiguousarray(contact).view(np.uint8),
                             np.ascontiguousarray(queries), margins, hull)
    assert margins.shape == (3, n) and hull.shape == (n, 8, 2)
    for i in range(n):
        legs = [leg for leg in range(2) if contact[leg, i]]
        if not legs:
            assert np.all(margins[:, i] == -np.inf) and np.isnan(hull[i]).all()
            continue
        pts = np.concatenate([corners[leg, i] for leg in legs] * (2 // len(legs)))[None]
        for k in range(3):
            q = queries[k, i]
            if not np.isfinite(q).all():
                assert margins[k, i] == -np.inf
                continue
            ref, ref_hull = support_margin(pts, np.array([True]), q[None])
            assert margins[k, i] == pytest.approx(ref[0], abs=1e-12), (k, i)
            assert margins[k, i] == pytest.approx(polygon_signed_distance(gift_wrap(pts[0]), q[None])[0], abs=1e-12)
        got = hull[i][~np.isnan(hull[i, :, 0])]
        want = ref_hull[0][~np.isnan(ref_hull[0, :, 0])]
        assert shoelace(got) == pytest.approx(shoelace(want), rel=1e-12) and shoelace(got) > 0
