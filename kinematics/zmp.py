"""Zero moment point and support polygon, vectorised over samples.

- :func:`zmp_lipm`: the inverted-pendulum ZMP of Eq. 4.5 from the COM.
- :func:`zmp_multimass`: the concentrated-mass ZMP of Eq. 4.3 (Eq. 4.1 without the link
  rotational terms).
- :func:`zmp_from_wrench`: the exact ZMP of Eq. 4.1 from the ground reaction wrench that
  inverse dynamics requires (includes the rotational inertia of every link).
- :func:`support_margin`: signed distance of a point to the convex hull of the soles in
  contact (positive inside), with the ordered hull for drawing.
"""

from __future__ import annotations

import numpy as np

GRAVITY = 9.81  # [m/s^2]


def zmp_lipm(com: np.ndarray, com_acc: np.ndarray, g: float = GRAVITY) -> np.ndarray:
    """Eq. 4.5: x_zmp = x_com - z_com / g * xdd_com (same for y). (N, 3) -> (N, 2) [m]."""
    return com[:, :2] - (com[:, 2:3] / g) * com_acc[:, :2]


def zmp_multimass(pos: np.ndarray, acc: np.ndarray, masses: np.ndarray, g: float = GRAVITY) -> np.ndarray:
    """Eq. 4.3 for (N, B, 3) mass positions and accelerations and (B,) masses. -> (N, 2) [m].

    x_zmp = (sum m (zdd + g) x - sum m xdd z) / sum m (zdd + g), likewise y; the ground is z = 0.
    """
    w = masses[None, :] * (acc[..., 2] + g)  # (N, B)
    den = w.sum(axis=1)
    out = np.empty((pos.shape[0], 2))
    for k in range(2):
        out[:, k] = (np.einsum("nb,nb->n", w, pos[..., k]) - np.einsum("b,nb,nb->n", masses, acc[..., k], pos[..., 2])) / den
    return out


def zmp_from_wrench(force: np.ndarray, moment_about_origin: np.ndarray) -> np.ndarray:
    """Eq. 4.1: the point on z = 0 where the ground wrench has no horizontal moment.

    force, moment_about_origin: (N, 3) ground reaction on the robot, moment about the world
    origin [N, N m]. Returns (N, 2) [m]; NaN where the vertical force is not positive.
    """
    fz = force[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        px = -moment_about_origin[:, 1] / fz
        py = moment_about_origin[:, 0] / fz
    out = np.stack([px, py], axis=1)
    out[fz <= 0] = np.nan
    return out


# Every ordered pair of 8 points: hull-edge candidates for two soles of 4 corners each.
_I, _J = np.nonzero(~np.eye(8, dtype=bool))


def support_margin(points: np.ndarray, valid: np.ndarray, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance from query points to the convex hull of ``points`` (inside positive).

    points: (N, 8, 2) sole corners of the feet (a single sole repeats its 4 corners);
    valid: (N,) False where no foot is down (margin -inf); queries: (K, N, 2) or (N, 2).
    Returns (margins (K, N) or (N,) [m], hull (N, 8, 2) counter-clockwise, NaN padded).

    An ordered pair (i, j) is a hull edge when every point lies on its left (or on it); the
    margin inside is the smallest distance to those edges' lines, outside it is minus the
    smallest distance to the edge segments.
    """
    single_query = queries.ndim == 2
    queries = queries[None] if single_query else queries
    n = points.shape[0]
    a = points[:, _I]  # (N, 56, 2)
    e = points[:, _J] - a
    length = np.hypot(e[..., 0], e[..., 1])  # (N, 56)
    rel = points[:, None, :, :] - a[:, :, None, :]  # (N, 56, 8, 2)
    cross = e[..., None, 0] * rel[..., 1] - e[..., None, 1] * rel[..., 0]  # (N, 56, 8)
    is_edge = np.all(cross >= -(1e-12 + 1e-9 * length[..., None]), axis=2) & (length > 1e-9)
    safe = np.where(length > 1e-9, length, 1.0)
    qa = queries[:, :, None, :] - a[None]  # (K, N, 56, 2)
    line = (e[..., 0] * qa[..., 1] - e[..., 1] * qa[..., 0]) / safe
    t = np.clip((qa * e).sum(axis=-1) / (safe * safe), 0.0, 1.0)
    seg = np.hypot(qa[..., 0] - t * e[..., 0], qa[..., 1] - t * e[..., 1])
    inside = np.all(line >= 0, axis=2, where=is_edge)
    inside_d = np.min(line, axis=2, where=is_edge, initial=np.inf)
    outside_d = np.min(seg, axis=2, where=is_edge, initial=np.inf)
    margin = np.where(inside, inside_d, -outside_d)
    margin = np.where(valid & np.isfinite(queries).all(axis=2), margin, -np.inf)

    # ordered hull for drawing: edge start points sorted by angle about the points' centroid
    on_hull = is_edge.reshape(n, 8, 7).any(axis=2)
    on_hull[:, 4:] &= ~np.all(points[:, 4:] == points[:, :4], axis=2)  # a repeated sole
    pts = np.where(on_hull[..., None], points, np.nan)
    centroid = points.mean(axis=1)  # inside the convex hull, so angles order its vertices
    ang = np.arctan2(pts[..., 1] - centroid[:, None, 1], pts[..., 0] - centroid[:, None, 0])
    order = np.argsort(np.where(np.isnan(ang), np.inf, ang), axis=1)
    hull = np.take_along_axis(pts, order[..., None], axis=1)
    hull[~valid] = np.nan
    return (margin[0] if single_query else margin), hull


def convex_hull(points: np.ndarray) -> np.ndarray:
    """(V, 2) counter-clockwise convex hull of (P, 2) points (Andrew's monotone chain)."""
    pts = np.unique(np.round(points, 12), axis=0)
    if len(pts) < 3:
        return pts
    pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))]

    def half(seq):
        out: list = []
        for p in seq:
            while len(out) >= 2 and (out[-1][0] - out[-2][0]) * (p[1] - out[-2][1]) - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0]) <= 1e-15:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def polygon_signed_distance(polygon: np.ndarray, query: np.ndarray) -> np.ndarray:
    """(Q,) signed distance of (Q, 2) points to a convex CCW polygon (V, 2): inside positive."""
    a = polygon
    e = np.roll(polygon, -1, axis=0) - a  # (V, 2)
    length = np.hypot(e[:, 0], e[:, 1])
    qa = query[:, None, :] - a[None]  # (Q, V, 2)
    line = (e[:, 0] * qa[..., 1] - e[:, 1] * qa[..., 0]) / length
    t = np.clip((qa * e).sum(-1) / (length * length), 0.0, 1.0)
    seg = np.hypot(qa[..., 0] - t * e[:, 0], qa[..., 1] - t * e[:, 1])
    inside = np.all(line >= 0, axis=1)
    return np.where(inside, line.min(axis=1), -seg.min(axis=1))
