"""numpy references of the compiled kernels (kinematics/_kernels.pyx), for the tests to compare
with: the concentrated-mass positions and ZMP (Eq. 4.3), the support margin, the ground wrench
shares and the leg torques, and pinocchio's RNEA inputs. Plain vectorised numpy, written
independently of the loops.
"""

from __future__ import annotations

import numpy as np

from gaitdeck.gait.analysis import central_differences
from gaitdeck.kinematics.dynamics import cross
from gaitdeck.kinematics.zmp import GRAVITY
from gaitdeck.kinematics.profile import LEGS
from gaitdeck.kinematics.leg_fk import leg_frames_in_hip
from gaitdeck.kinematics.robot_model import RobotModel


def body_positions_reference(model: RobotModel, pelvis_in_world: np.ndarray, leg_frames: np.ndarray) -> np.ndarray:
    """World positions of every concentrated mass.

    pelvis_in_world: (N, 4, 4); leg_frames: (2, N, 8, 4, 4) from :func:`leg_frames_in_hip`.
    Returns (N, B, 3) with B = 2 L + U ordered right-leg bodies, left-leg bodies, upper body.
    """
    mp = model.mass_points
    out = []
    for leg_i, leg in enumerate(LEGS):
        hip = np.eye(4)
        hip[:3, 3] = model.profile.hip_origin_in_pelvis(leg)
        hip_in_world = pelvis_in_world @ hip  # (N, 4, 4)
        frames = leg_frames[leg_i][:, mp.leg_frame_index]  # (N, L, 4, 4)
        # the profile's bodies are the right leg's; the left leg's are mirrored in y
        side = np.array([1.0, 1.0 if leg == "right" else -1.0, 1.0])
        zero = leg_frames_in_hip(model.profile, np.zeros((1, 6)))[0]
        com_local = np.array([np.linalg.inv(zero[b.joint_index + 1]) @ np.append(side * b.com_m, 1.0)
                              for b in model.profile.leg_bodies])
        local = np.einsum("nlij,lj->nli", frames, com_local)  # in frame 0
        out.append(np.einsum("nij,nlj->nli", hip_in_world, local)[..., :3])
    upper = np.einsum("nij,uj->nui", pelvis_in_world[:, :3, :3], mp.upper_com_in_pelvis) + pelvis_in_world[:, None, :3, 3]
    out.append(upper)
    return np.concatenate(out, axis=1)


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


def _chords(z, origin, rot, lo, hi, u):
    """For directions u (S, 2): whether the ray z + t u meets sole 0 and z - t u sole 1 (S,),
    and the two chords (t0, t1) each (Liang-Barsky on each rectangle)."""
    chords, ok = [], np.ones(u.shape[0], dtype=bool)
    for leg, sign in ((0, 1.0), (1, -1.0)):
        o = rot[leg].T @ (z - origin[leg])
        d = sign * u @ rot[leg]  # R^T (sign u), row form
        t0, t1 = np.zeros(u.shape[0]), np.full(u.shape[0], np.inf)
        for ax in range(2):
            flat = np.abs(d[:, ax]) < 1e-15
            ok &= ~flat | ((lo[leg, ax] <= o[ax]) & (o[ax] <= hi[leg, ax]))
            with np.errstate(divide="ignore", invalid="ignore"):
                a, b = (lo[leg, ax] - o[ax]) / d[:, ax], (hi[leg, ax] - o[ax]) / d[:, ax]
            t0 = np.where(flat, t0, np.maximum(t0, np.minimum(a, b)))
            t1 = np.where(flat, t1, np.minimum(t1, np.maximum(a, b)))
        ok &= t0 <= t1
        chords.append((t0, t1))
    return ok, chords


def _segment_through(z, wanted, origin, rot, lo, hi, steps=72000):
    """The held case of the split: among the lines through z that meet sole 0 on one side and
    sole 1 on the other, the one nearest the direction wanted[0] - wanted[1]; on it each centre
    of pressure the point of its sole's chord nearest the wanted one. Worked here by trying
    ``steps`` directions over the turn at once, then twice again 2000 times finer around the
    best (to ~1e-11 rad), clipping the rays to each rectangle; None when no such line exists.
    Returns ((2, 2) cops, share of foot 0)."""
    r = wanted[0] - wanted[1]
    base = np.arctan2(r[1], r[0])
    dth = np.linspace(-np.pi, np.pi, steps + 1)
    step = dth[1] - dth[0]
    best = None
    for _ in range(3):
        u = np.stack([np.cos(base + dth), np.sin(base + dth)], axis=1)
        ok, chords = _chords(z, origin, rot, lo, hi, u)
        if not ok.any():
            if best is None:
                return None
            break
        k = np.flatnonzero(ok)[np.argmin(np.abs(dth[ok]))]
        best = (dth[k], [(t0[k], t1[k]) for t0, t1 in chords])
        dth = np.clip(np.linspace(dth[k] - 2 * step, dth[k] + 2 * step, 8001), -np.pi, np.pi)
        step = dth[1] - dth[0]
    th, ((a0, a1), (b0, b1)) = best
    u = np.array([np.cos(base + th), np.sin(base + th)])
    ta = np.clip((wanted[0] - z) @ u, a0, a1)
    tb = np.clip(-(wanted[1] - z) @ u, b0, b1)
    return np.stack([z + ta * u, z - tb * u]), (tb / (ta + tb) if ta + tb > 0 else 0.5)


def contact_split(zmp: np.ndarray, feet_world: np.ndarray, corners_in_foot: np.ndarray,
                  contact: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """numpy form of the centre-line split (kinematics/dynamics.py): (share (2, N), cop (2, N, 2)).

    zmp: (N, 2); feet_world: (2, N, 4) x, y, z, yaw; corners_in_foot: (2, 4, 2) each leg's
    sole, or (4, 2) one for both; contact: (2, N). A foot off the ground has share 0 and a NaN
    centre of pressure.
    """
    corners_in_foot = np.broadcast_to(corners_in_foot, (2, 4, 2))
    n = zmp.shape[0]
    yaw = feet_world[..., 3]
    rot = np.stack([np.stack([np.cos(yaw), -np.sin(yaw)], -1), np.stack([np.sin(yaw), np.cos(yaw)], -1)], -2)
    origin = feet_world[..., :2]
    centre = origin + np.einsum("lnij,lj->lni", rot, corners_in_foot.mean(axis=1))
    lo, hi = corners_in_foot.min(axis=1), corners_in_foot.max(axis=1)  # (2, 2) each leg's bounds

    def into_sole(points):  # (2, N, 2) world -> the nearest point of each sole
        local = np.einsum("lnji,lnj->lni", rot, points - origin)  # R^T (p - o)
        return origin + np.einsum("lnij,lnj->lni", rot, np.clip(local, lo[:, None], hi[:, None]))

    both = contact[0] & contact[1]
    z = np.where(np.isnan(zmp), centre.mean(axis=0), zmp)
    d = centre[0] - centre[1]
    dd = (d * d).sum(-1)
    lam = np.where(dd > 0, np.clip(((z - centre[1]) * d).sum(-1) / np.where(dd > 0, dd, 1.0), 0.0, 1.0), 0.5)
    e = z - (lam[:, None] * centre[0] + (1 - lam[:, None]) * centre[1])
    wanted = centre + e[None]
    cop = into_sole(wanted)
    held = np.abs(cop - wanted).max(axis=(0, 2)) > 1e-12
    d2 = cop[0] - cop[1]
    dd2 = (d2 * d2).sum(-1)
    relam = np.clip(((z - cop[1]) * d2).sum(-1) / np.where(dd2 > 0, dd2, 1.0), 0.0, 1.0)
    lam = np.where(held & (dd2 > 0), relam, lam)
    for i in np.flatnonzero(held & both):  # a segment through the ZMP, when one meets both soles
        found = _segment_through(z[i], wanted[:, i], origin[:, i], rot[:, i], lo, hi)
        if found is not None:
            cop[:, i], lam[i] = found
    share = np.zeros((2, n))
    share[0, both], share[1, both] = lam[both], 1 - lam[both]
    out = np.full((2, n, 2), np.nan)
    out[:, both] = cop[:, both]
    for leg in range(2):
        alone = contact[leg] & ~both
        share[leg, alone] = 1.0
        out[leg, alone] = np.where(np.isnan(zmp[alone]), centre[leg, alone], zmp[alone])
    return share, out


def leg_joint_torques(
    tau_legs: np.ndarray,
    joint_axes_world: np.ndarray,
    joint_origins_world: np.ndarray,
    force: np.ndarray,
    moment_about_origin: np.ndarray,
    share: np.ndarray,
    cop: np.ndarray,
) -> np.ndarray:
    """(2, N, 6) joint torques with each foot's part of the ground wrench applied at its
    centre of pressure [N m].

    tau_legs: (2, N, 6) RNEA leg torques; joint_axes_world, joint_origins_world: (2, N, 6, 3);
    force, moment_about_origin: (N, 3); share (2, N), cop (2, N, 2) from :func:`contact_split`.
    Foot i: F_i = a_i F at p_i = (cop_i, 0), moment a_i (M_o - pbar x F) about p_i.
    """
    p = np.zeros(share.shape + (3,))
    p[..., :2] = np.where(share[..., None] > 0, np.nan_to_num(cop), 0.0)
    pbar = (share[..., None] * p).sum(axis=0)  # (N, 3)
    f = share[..., None] * force[None]  # (2, N, 3)
    m = share[..., None] * (moment_about_origin - cross(pbar, force))[None]
    lever = p[:, :, None, :] - joint_origins_world  # (2, N, 6, 3): p_i - o_j
    moment_about_joint = m[:, :, None, :] + cross(lever, f[:, :, None, :])
    return tau_legs - (joint_axes_world * moment_about_joint).sum(axis=-1)


def rnea_inputs_reference(model: RobotModel, pelvis: np.ndarray, yaw: np.ndarray, torso_pitch: float, q: np.ndarray,
                          k: int, dt: float):
    """numpy reference of ``_kernels.rnea_inputs``: (qpin, vpin, apin, dq, ddq) over samples
    0..n-1 of a window padded by k samples.

    Free-flyer velocity / acceleration in pelvis coordinates (pinocchio's convention):
    v = (R^T pdot, R^T w), a = (R^T pddot - w_l x v_l, R^T wdot) with w = (0, 0, yawdot).
    """
    dq, ddq = central_differences(q, k, dt, axis=1)
    pdot, pddot = central_differences(pelvis[:, :3, 3], k, dt)
    yawdot, yawddot = central_differences(yaw, k, dt)
    inner = slice(k, pelvis.shape[0] - k)
    RT = np.swapaxes(pelvis[inner, :3, :3], 1, 2)
    omega_l = RT[:, :, 2] * yawdot[:, None]
    v_l = (RT @ pdot[:, :, None])[..., 0]
    a_l = (RT @ pddot[:, :, None])[..., 0] - cross(omega_l, v_l)
    n, nv = RT.shape[0], model.model.nv
    qpin = model.configuration(pelvis[inner], q[:, inner])
    vpin = np.zeros((n, nv))
    apin = np.zeros((n, nv))
    vpin[:, :3], vpin[:, 3:6] = v_l, omega_l
    apin[:, :3], apin[:, 3:6] = a_l, RT[:, :, 2] * yawddot[:, None]
    for leg in range(2):
        vpin[:, model.leg_v_index[leg]] = dq[leg]
        apin[:, model.leg_v_index[leg]] = ddq[leg]
    return qpin, vpin, apin, dq, ddq
