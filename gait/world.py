"""Where the feet stood (footprints), and the pelvis and foot poses of a walking-frame path.

The world integration runs compiled (``_kernels.walk_cycle``): while a foot is the stance
foot its world pose is held, so the walking frame is W(t) = F o foot(t)^-1 (planar poses).
In double support the foot that touched down first stays pinned and the pelvis hands over to
the other one by a smoothstep; a relative motion of the feet while both are down (the fight
of section 4.3) is measured as a double-support conflict, never hidden; in flight W keeps its
velocity. Its numpy form, which the tests compare it with, is in tests/gait/references.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .trajectory import LEGS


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


def footprints(feet_world: np.ndarray, contact_w: np.ndarray, corners_local: np.ndarray, dt: float, period: float,
               n: int) -> tuple[Footprint, ...]:
    """One footprint per contact interval that overlaps samples 0..n-1 of the window.

    feet_world: (2, n+2, 4) over samples -1..n; a footprint is where the foot stood at its
    first sample in the window; slip_m is how far it moved while down.
    """
    out = []
    m = contact_w.shape[1]
    padded = np.zeros((2, m + 2), dtype=np.int8)
    padded[:, 1:-1] = contact_w
    legs, edges = np.nonzero(np.diff(padded, axis=1))  # starts and ends alternate per leg
    runs = [(int(legs[k]), int(edges[k]), int(edges[k + 1])) for k in range(0, len(edges), 2)]
    last_start = {leg: s0 for leg, s0, e in runs if e == m}  # the contact still on at the window end
    first_end = {leg: e for leg, s0, e in runs if s0 == 0}  # the contact already on at the window start
    for leg, s0, e in runs:  # contact over window samples s0 .. e-1 (window sample i is cycle sample i - 1)
        if e <= 1 or s0 >= m - 1:
            continue
        s_in = max(s0, 1)
        t_on = (s0 - 1) * dt
        if s0 == 0 and last_start.get(leg, 0) > 0:
            # on at t = 0: by periodicity it began where the contact at the end of the cycle began
            t_on = (last_start[leg] - 1 - n) * dt
        t_off = (e - 1) * dt
        if e == m and first_end.get(leg, m) < m:  # still on at the end: it lifts where the first one did
            t_off = (first_end[leg] - 1 + n) * dt
        x, y, _, yaw = feet_world[leg, s_in].tolist()
        c_, sn = math.cos(yaw), math.sin(yaw)
        corners = corners_local @ np.array([[c_, sn], [-sn, c_]]) + (x, y)
        seg = feet_world[leg, s_in:min(e, m - 1), :2]
        slip = float(np.hypot(seg[:, 0] - x, seg[:, 1] - y).max()) if len(seg) else 0.0
        out.append(Footprint(leg=LEGS[leg], t_on_s=t_on, t_off_s=t_off, x=x, y=y, yaw=yaw,
                             corners=corners, slip_m=slip))
    out.sort(key=lambda f: f.t_on_s)
    return tuple(out)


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
