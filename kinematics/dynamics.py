"""Joint torques over a gait cycle: inverse dynamics with the ground carrying the robot.

Pinocchio's RNEA on the free-flyer model gives the joint torques of the motion with no
contact and, in its first six entries, the wrench the pelvis would need. The ground must
supply exactly that wrench through the feet in contact (the role of Eq. 3.23 in the text,
which writes the leg's Euler-Lagrange equations by hand). In single support the stance
foot carries all of it. In double support it is split between the feet linearly by where
the ZMP lies along the line joining the two sole centres (the foot under the ZMP carries
all, halfway carries half), a common rule for position-controlled bipeds. Each leg joint
then loses the moment of its foot's share about the joint axis:

    tau_j = tau_rnea_j - u_j . (M_p + (p - o_j) x F)           (J_foot^T f for a revolute joint)

with u_j, o_j the joint axis and origin and (F, M_p) the foot's wrench about point p.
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


def contact_shares(zmp: np.ndarray, sole_centers: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """(2, N) share of the ground wrench each foot carries (sums to 1 where any foot is down).

    zmp: (N, 2); sole_centers: (2, N, 2) world x-y of each sole centre; contact: (2, N).
    """
    d = sole_centers[0] - sole_centers[1]  # left -> right
    dd = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
    rel = np.nan_to_num(zmp) - sole_centers[1]
    both = contact[0] & contact[1]
    # coincident sole centres give no line to project on: split evenly
    lam = np.where(dd > 0, np.clip((rel[:, 0] * d[:, 0] + rel[:, 1] * d[:, 1]) / np.where(dd > 0, dd, 1.0), 0.0, 1.0), 0.5)
    share = np.ascontiguousarray(contact, dtype=float)
    share[0, both] = lam[both]
    share[1, both] = 1.0 - lam[both]
    return share


def leg_joint_torques(
    tau_legs: np.ndarray,
    joint_axes_world: np.ndarray,
    joint_origins_world: np.ndarray,
    force: np.ndarray,
    moment_about_pelvis: np.ndarray,
    pelvis_position: np.ndarray,
    share: np.ndarray,
) -> np.ndarray:
    """(2, N, 6) joint torques with the ground wrench applied at the feet [N m].

    tau_legs: (2, N, 6) RNEA leg torques; joint_axes_world, joint_origins_world: (2, N, 6, 3);
    force, moment_about_pelvis: (N, 3); pelvis_position: (N, 3); share: (2, N).
    """
    lever = pelvis_position[None, :, None, :] - joint_origins_world  # (2, N, 6, 3): p - o_j
    f = share[..., None] * force[None]  # (2, N, 3)
    m = share[..., None] * moment_about_pelvis[None]
    moment_about_joint = m[:, :, None, :] + cross(lever, f[:, :, None, :])
    return tau_legs - (joint_axes_world * moment_about_joint).sum(axis=-1)
