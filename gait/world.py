"""Where the feet stood (footprints), and the pelvis and foot poses of a walking-frame path.

The world integration runs compiled (``_kernels.walk_cycle``): while a foot is the stance
foot its world pose is held, so the walking frame is W(t) = F o foot(t)^-1 (planar poses).
In double support the foot that touched down first stays pinned and the pelvis hands over to
the other one by a smoothstep; a relative motion of the feet while both are down (the fight
of section 4.3) is measured as a double-support conflict, never hidden; in flight W keeps its
velocity. Its numpy form, which the tests compare it with, is in tests/gait/references.py.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Footprint:
    """One contact of one foot: where it stood and when [m, rad, s]."""

    leg: str
    t_on_s: float
    t_off_s: float
    x: float
    y: float
    yaw: float
    corners: np.ndarray  # (4, 2) sole rectangle in the world x-y plane
    slip_m: float  # how far the foot slid while down (double-support conflict), 0 when pinned

    def to_dict(self) -> dict:
        return {
            "leg": self.leg, "t_on_s": self.t_on_s, "t_off_s": self.t_off_s, "x": self.x, "y": self.y,
            "yaw": self.yaw, "corners": self.corners.tolist(), "slip_m": self.slip_m,
        }


def pelvis_and_foot_poses(walk: np.ndarray, feet_in_walk: np.ndarray, feet_yaw: np.ndarray,
                          hip_height: float | np.ndarray, torso_pitch: float | np.ndarray,
                          hip_y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pelvis pose in the world and each foot's pose in its hip frame 0 (numpy reference).

    walk: (M, 3) walking frame (x, y, yaw); feet_in_walk: (2, M, 3) [m] (z = lift);
    feet_yaw: (2, M) [rad]; hip_height [m] and torso_pitch [rad]: one value or (M,), one a
    sample (a ramp between sets); hip_y: (2,) hip origin y in the pelvis frame [m].
    Returns pelvis (M, 4, 4) = W o T(0, 0, H) o Ry(pitch) and poses (2, M, 4, 4) with
    R = Ry(-pitch) Rz(yaw_foot), p = Ry(-pitch) (foot - hip) expressed in W.
    """
    height, pitch = np.asarray(hip_height, dtype=float), np.asarray(torso_pitch, dtype=float)
    c, s = np.cos(pitch), np.sin(pitch)
    ry = np.zeros(pitch.shape + (3, 3))  # (3, 3) or (M, 3, 3)
    ry[..., 0, 0], ry[..., 0, 2], ry[..., 1, 1], ry[..., 2, 0], ry[..., 2, 2] = c, s, 1.0, -s, c

    def rot_z(yaw):
        out = np.zeros(yaw.shape + (3, 3))
        out[..., 0, 0] = np.cos(yaw)
        out[..., 0, 1] = -np.sin(yaw)
        out[..., 1, 0] = np.sin(yaw)
        out[..., 1, 1] = np.cos(yaw)
        out[..., 2, 2] = 1.0
        return out

    m = walk.shape[0]
    pelvis = np.zeros((m, 4, 4))
    pelvis[:, :3, :3] = rot_z(walk[:, 2]) @ ry
    pelvis[:, :2, 3] = walk[:, :2]
    pelvis[:, 2, 3] = height
    pelvis[:, 3, 3] = 1.0
    poses = np.zeros((2, m, 4, 4))
    poses[..., :3, :3] = np.swapaxes(ry, -1, -2) @ rot_z(feet_yaw)
    hips = np.zeros((2, m, 3))
    hips[..., 1] = np.asarray(hip_y, dtype=float)[:, None]
    hips[..., 2] = height
    # row-vector form of Ry(-pitch) @ (foot - hip), each sample with its own Ry
    poses[..., :3, 3] = ((feet_in_walk - hips)[..., None, :] @ ry)[..., 0, :]
    poses[..., 3, 3] = 1.0
    return pelvis, poses
