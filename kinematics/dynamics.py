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


def ground_wrench(tau_base: np.ndarray, pelvis_in_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World force and moment (about the pelvis origin) the ground must apply.

    tau_base: (N, 6) free-flyer part of RNEA (linear, angular; pelvis frame). Returns
    (force (N, 3) [N], moment (N, 3) [N m]).
    """
    R = pelvis_in_world[:, :3, :3]
    force = np.einsum("nij,nj->ni", R, tau_base[:, :3])
    moment = np.einsum("nij,nj->ni", R, tau_base[:, 3:])
    return force, moment


def contact_shares(zmp: np.ndarray, sole_centers: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """(2, N) share of the ground wrench each foot carries (sums to 1 where any foot is down).

    zmp: (N, 2); sole_centers: (2, N, 2) world x-y of each sole centre; contact: (2, N).
    """
    d = sole_centers[0] - sole_centers[1]  # left -> right
    dd = np.einsum("ni,ni->n", d, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.einsum("ni,ni->n", np.nan_to_num(zmp) - sole_centers[1], d) / dd
    lam = np.clip(np.nan_to_num(lam, nan=0.5), 0.0, 1.0)
    share = np.empty(contact.shape)
    share[0] = np.where(contact[0] & contact[1], lam, contact[0].astype(float))
    share[1] = np.where(contact[0] & contact[1], 1.0 - lam, contact[1].astype(float))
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
    moment_about_joint = m[:, :, None, :] + np.cross(lever, f[:, :, None, :])
    return tau_legs - np.einsum("lnjk,lnjk->lnj", joint_axes_world, moment_about_joint)
