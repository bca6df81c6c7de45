"""The ground wrench that carries the robot, and the rule that shares it between the feet.

Pinocchio's RNEA on the free-flyer model gives, in its first six entries, the wrench the
pelvis would need; the ground supplies it through the feet in contact (the role of Eq. 3.23).
Single support: the stance foot carries all of it. Double support: it is split linearly by
where the ZMP lies along the line between the sole centres. Each leg joint then loses the
moment of its foot's share about its axis, tau_j = tau_rnea_j - u_j . (M_p + (p - o_j) x F).
The share and torque loops run compiled (``_kernels.contact_shares``, ``_kernels.leg_torques``);
their numpy forms are in tests/kinematics/references.py.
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
