"""Leg forward kinematics from the D-H table (Eq. 2.1-2.9), vectorised over samples.

Angles are the Table 2.1 joint angles [rad] in the order of ``JOINTS``; poses are 4x4
homogeneous transforms of the foot frame (at the sole, axes parallel to frame 0 when the
leg is straight) in that leg's hip origin frame 0 [m].
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only: profile.py uses this module to check a D-H table
    from .profile import RobotProfile


def dh_transforms(theta: np.ndarray, alpha: np.ndarray, a: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Eq. 2.1 for every sample and row: (..., 4, 4) from (...,) D-H parameters."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    out = np.zeros(np.broadcast(theta, alpha, a, d).shape + (4, 4))
    out[..., 0, 0] = ct
    out[..., 0, 1] = -ca * st
    out[..., 0, 2] = sa * st
    out[..., 0, 3] = a * ct
    out[..., 1, 0] = st
    out[..., 1, 1] = ca * ct
    out[..., 1, 2] = -sa * ct
    out[..., 1, 3] = a * st
    out[..., 2, 1] = sa
    out[..., 2, 2] = ca
    out[..., 2, 3] = d
    out[..., 3, 3] = 1.0
    return out


def leg_frames_in_hip(profile: RobotProfile, q: np.ndarray, leg: str = "right") -> np.ndarray:
    """D-H frames 0..6 and the foot frame F of ``leg``, each in frame 0.

    q: (N, 6) joint angles [rad]. Returns (N, 8, 4, 4): index 0 is frame 0 (identity),
    i is frame i of Table 2.1 (joint i+1 rotates about its z axis), 7 is the foot frame
    H_F^0 (Eq. 2.9). The legs share one table unless the profile gives the left its own
    (``RobotProfile.dh_rows_of``).
    """
    q = np.asarray(q, dtype=float)
    n = q.shape[0]
    rows, foot_rotation = profile.dh_rows_of(leg)
    local = dh_transforms(q + rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3])
    frames = np.empty((n, 8, 4, 4))
    frames[:, 0] = np.eye(4)
    for i in range(6):  # Eq. 2.9: H_i^0 = H_{i-1}^0 H_i^{i-1}
        frames[:, i + 1] = frames[:, i] @ local[:, i]
    foot = np.eye(4)
    foot[:3, :3] = foot_rotation  # Eq. 2.8
    frames[:, 7] = frames[:, 6] @ foot
    return frames


def foot_pose_in_hip(profile: RobotProfile, q: np.ndarray, leg: str = "right") -> np.ndarray:
    """H_F^0 of Eq. 2.9: (N, 4, 4) foot poses of ``leg`` in frame 0 for (N, 6) joint angles [rad]."""
    rows, foot_rotation = profile.dh_rows_of(leg)
    return foot_pose_of_rows(rows, foot_rotation, q)


def foot_pose_of_rows(rows: np.ndarray, foot_rotation: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Eq. 2.9 for (6, 4) D-H rows (theta_offset, alpha [rad], a, d [m]) and the foot frame's
    rotation (Eq. 2.8): (N, 4, 4) from (N, 6) joint angles [rad]."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    local = dh_transforms(q + rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3])
    out = local[:, 0]
    for i in range(1, 6):
        out = out @ local[:, i]
    foot = np.eye(4)
    foot[:3, :3] = foot_rotation
    return out @ foot


def zero_pose_frames(profile: RobotProfile, leg: str = "right") -> np.ndarray:
    """(8, 4, 4) the frames of :func:`leg_frames_in_hip` with every joint at zero."""
    return leg_frames_in_hip(profile, np.zeros((1, 6)), leg)[0]
