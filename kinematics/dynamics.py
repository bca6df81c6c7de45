"""The ground wrench that carries the robot, and the rule that splits it between the feet.

Pinocchio's RNEA on the free-flyer model gives, in its first six entries, the wrench the
pelvis would need; the ground supplies it through the feet in contact (the role of Eq. 3.23).
Single support: the stance foot carries all of it, at the ZMP (Eq. 4.1). Double support
(``_kernels.contact_split``, the "centre-line split": the dissertation's Eq. 3.23 does not say
how the feet share the wrench, so this is gaitdeck's rule): foot i carries the share a_i of the
force, a_i from where the ZMP lies along the line between the sole centres (a linear
distribution), at its own centre of pressure p_i: its
sole centre moved by the ZMP's offset from that line. Where a sole edge holds one back, the
split is the segment through the ZMP whose direction is nearest the centre line's, each end
the point of its sole's chord nearest the wanted p_i, so the ZMP stays exactly where it is
anywhere in the hull of the two soles (only a ZMP outside that hull re-splits along p_1 p_2,
nearest it). Its moment about p_i is a_i (M_o - pbar x F), pbar =
sum a_k p_k, so the feet together give the whole wrench exactly, and a foot's pressure never
leaves its sole: standing symmetric, each foot's load is under its own ankle, not between the
feet. Each leg joint then loses the moment of its foot's part about its axis,
tau_j = tau_rnea_j - u_j . (M_i + (p_i - o_j) x F_i) (``_kernels.leg_torques``). Their numpy
forms are in tests/kinematics/references.py.
"""

from __future__ import annotations

import numpy as np


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (of length 3); several times cheaper than np.cross on small arrays."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def ground_wrench(tau_base: np.ndarray, pelvis_in_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World force and moment (about the pelvis origin) the ground must apply.

    tau_base: (N, 6) free-flyer part of RNEA (linear, angular; pelvis frame). Returns
    (force (N, 3) [N], moment (N, 3) [N m]).
    """
    R = pelvis_in_world[:, :3, :3]
    force = (R @ tau_base[:, :3, None])[..., 0]
    moment = (R @ tau_base[:, 3:, None])[..., 0]
    return force, moment


def sole_box(corners_in_foot: np.ndarray) -> np.ndarray:
    """Each leg's sole rectangle of ``profile.sole_corners_in_foot()`` (2, 4, 2) as (2, 4) rows
    (x min, x max, y min, y max) in its foot frame [m], the form the split kernel clips to."""
    c = np.asarray(corners_in_foot, dtype=float)
    return np.ascontiguousarray(np.stack([c[:, :, 0].min(1), c[:, :, 0].max(1), c[:, :, 1].min(1), c[:, :, 1].max(1)],
                                         axis=1))
