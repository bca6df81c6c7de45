"""Humanoid URDFs written by the tests, covering what public robots' files do.

:func:`humanoid_urdf` builds a robot at its all-zero pose in the trunk's frame, then writes
each joint relative to its parent the way URDF wants it. Variants: joint frames rotated by
random rpy (the axes then written in the rotated frame), axes reversed, fixed joints between
the moving ones (with masses), a knee and an ankle set forward of the hip-ankle line, a knee
bent and a foot pitched at the zero pose, arms and a head, inertial frames rotated, products
of inertia. The left leg is the right one's mirror image (positions y -> -y, axes as
pseudovectors: -M a), its axes then reversed at random too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gaitdeck.kinematics.urdf_file import rpy_matrix

ROLES = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
AXES = {"hip_yaw": (0, 0, 1), "hip_roll": (1, 0, 0), "hip_pitch": (0, 1, 0), "knee": (0, 1, 0),
        "ankle_pitch": (0, 1, 0), "ankle_roll": (1, 0, 0)}


@dataclass
class Variant:
    seed: int = 0
    rotated_frames: bool = False
    reversed_axes: bool = False
    fixed_joints: bool = False
    arms_and_head: bool = False
    knee_forward_m: float = 0.0  # the knee axis ahead of the hip-ankle line at the straight pose
    ankle_forward_m: float = 0.0  # the ankle centre ahead of the hip at the straight pose
    knee_bent_rad: float = 0.0  # the zero pose: thigh forward by half, shin back by half
    foot_pitch_rad: float = 0.0  # the zero pose: the foot pitched
    hip_m: tuple = (0.01, -0.055, -0.09)  # the right hip centre in the trunk's frame
    thigh_m: float = 0.22
    shin_m: float = 0.21
    sole_drop_m: float = 0.035  # ankle centre to the sole
    tilt_yaw_rad: float = 0.0  # > 0 breaks the closed form (hip yaw axis tilted, NAO-like)
    ankle_side_m: float = 0.0  # != 0: the ankle off the hip's pitch plane (no path applies yet)
    roll_below_m: float = 0.0  # > 0: the hip roll axis below the yaw-pitch point (the numerical path)
    ankle_gap_m: float = 0.0  # > 0: the ankle roll axis below the pitch axis (the numerical path)
    drop_joint: str | None = None  # make this leg joint fixed (a 5-joint leg)
    inertia_scale: dict = field(default_factory=dict)  # link -> factor (units slips)
    inertia_override: dict = field(default_factory=dict)  # link -> (ixx, iyy, izz, ixy, ixz, iyz)
    continuous: tuple = ()  # leg joints written as continuous (no limits)
    with_collision: bool = True
    sole_out_m: float = 0.0  # the sole's centre this far outboard of the ankle
    foot_mesh: str | None = None  # the foot's collision as this mesh file (a 0.2 x 0.11 x 0.03 m box centred)
    one_leg: bool = False
    toe: bool = False  # a toe joint below the foot: a 7-joint leg
    loop: bool = False
    limits_deg: dict = field(default_factory=lambda: {"hip_yaw": (-40, 40), "hip_roll": (-25, 35),
                                                      "hip_pitch": (-80, 30), "knee": (-5, 120),
                                                      "ankle_pitch": (-50, 50), "ankle_roll": (-25, 25)})


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _fmt(v) -> str:
    return " ".join(repr(float(x)) for x in v)


def _rpy_of(rot: np.ndarray) -> tuple[float, float, float]:
    pitch = math.asin(max(-1.0, min(1.0, -rot[2, 0])))
    return math.atan2(rot[2, 1], rot[2, 2]), pitch, math.atan2(rot[1, 0], rot[0, 0])


class _Writer:
    def __init__(self, rng: np.random.Generator, v: Variant):
        self.rng, self.v = rng, v
        self.frames = {"trunk": np.eye(4)}  # link -> its frame at the zero pose, in the trunk's
        self.links, self.joints = [], []

    def frame(self, pos, rotated: bool) -> np.ndarray:
        f = np.eye(4)
        f[:3, 3] = pos
        if rotated:
            f[:3, :3] = rpy_matrix(*self.rng.uniform(-math.pi, math.pi, 3))
        return f

    def link(self, name: str, frame: np.ndarray, mass: float = 0.0, com=None, inertia_w=None, box=None,
             mesh: str | None = None):
        """A link at ``frame``; its COM ``com`` and inertia ``inertia_w`` (3, 3) in the trunk's axes."""
        self.frames[name] = frame
        parts = [f'  <link name="{name}">']
        if mass > 0:
            rin = rpy_matrix(*self.rng.uniform(-math.pi, math.pi, 3)) if self.v.rotated_frames else np.eye(3)
            r = frame[:3, :3] @ rin  # the inertial frame's axes in the trunk's
            local = r.T @ inertia_w @ r
            if name in self.v.inertia_override:
                local = np.array(self.v.inertia_override[name], dtype=float)
                ixx, iyy, izz, ixy, ixz, iyz = (float(x) for x in local)
            else:
                local = local * self.v.inertia_scale.get(name, 1.0)
                ixx, iyy, izz, ixy, ixz, iyz = (float(x) for x in (local[0, 0], local[1, 1], local[2, 2], local[0, 1],
                                                                   local[0, 2], local[1, 2]))
            xyz = frame[:3, :3].T @ (np.asarray(com) - frame[:3, 3])
            parts.append(f'    <inertial><origin xyz="{_fmt(xyz)}" rpy="{_fmt(_rpy_of(frame[:3, :3].T @ r))}"/>'
                         f'<mass value="{float(mass)!r}"/><inertia ixx="{ixx!r}" ixy="{ixy!r}" ixz="{ixz!r}" '
                         f'iyy="{iyy!r}" iyz="{iyz!r}" izz="{izz!r}"/></inertial>')
        if box is not None:
            size, centre, rot = box
            local_rot = frame[:3, :3].T @ rot
            xyz = frame[:3, :3].T @ (np.asarray(centre) - frame[:3, 3])
            shape = f'<mesh filename="{mesh}"/>' if mesh else f'<box size="{_fmt(size)}"/>'
            parts.append(f'    <collision><origin xyz="{_fmt(xyz)}" rpy="{_fmt(_rpy_of(local_rot))}"/>'
                         f'<geometry>{shape}</geometry></collision>')
        parts.append("  </link>")
        self.links.append("\n".join(parts))

    def joint(self, name: str, kind: str, parent: str, child: str, axis_w=None, limit=None):
        origin = np.linalg.inv(self.frames[parent]) @ self.frames[child]
        text = (f'  <joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
                f'<origin xyz="{_fmt(origin[:3, 3])}" rpy="{_fmt(_rpy_of(origin[:3, :3]))}"/>')
        if axis_w is not None:
            text += f'<axis xyz="{_fmt(self.frames[child][:3, :3].T @ np.asarray(axis_w, dtype=float))}"/>'
        if limit is not None:
            lo, hi = limit
            text += f'<limit lower="{float(lo)!r}" upper="{float(hi)!r}" effort="9.5" velocity="6.5"/>'
        self.joints.append(text + "</joint>")


def _box_inertia(m: float, size) -> np.ndarray:
    x, y, z = size
    return m / 12 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])


def humanoid_urdf(v: Variant | None = None) -> str:
    """The URDF text of the variant's robot (module doc)."""
    v = v or Variant()
    rng = np.random.default_rng(v.seed)
    w = _Writer(rng, v)
    w.link("trunk", np.eye(4), 3.2, [0.005, 0.0, 0.12],
           _box_inertia(3.2, (0.12, 0.2, 0.3)) + np.array([[0, 2e-4, 0], [2e-4, 0, 0], [0, 0, 0]]))
    sides = (("right", -1.0), ("left", 1.0)) if not v.one_leg else (("right", -1.0),)
    for side, _ in sides:
        m_ = np.diag([1.0, -1.0, 1.0]) if side == "left" else np.eye(3)  # the left leg: the right's mirror
        hip = np.array(v.hip_m, dtype=float)
        ph = _rot_y(-v.knee_bent_rad / 2)  # thigh forward at zero
        ps = _rot_y(v.knee_bent_rad / 2)  # shin back
        # the straight leg: knee ahead by knee_forward, ankle ahead by ankle_forward
        knee_s = np.array([v.knee_forward_m, 0.0, -v.thigh_m])
        ankle_s = np.array([v.ankle_forward_m, v.ankle_side_m, -(v.thigh_m + v.shin_m)])
        knee = hip + ph @ knee_s
        ankle = knee + ps @ ph @ (ankle_s - knee_s)
        foot_rot = _rot_y(v.foot_pitch_rad)
        s = f"{side[0]}_"
        yaw_axis = _rot_y(v.tilt_yaw_rad) @ np.array([0, 0, 1.0])
        axes = {"hip_yaw": yaw_axis, "hip_roll": np.array([1.0, 0, 0]), "hip_pitch": ph @ [0, 1.0, 0],
                "knee": ph @ [0, 1.0, 0], "ankle_pitch": ph @ [0, 1.0, 0], "ankle_roll": foot_rot @ [1.0, 0, 0]}
        # each joint frame somewhere on its axis (as CAD exports put them)
        points = {"hip_yaw": hip + 0.03 * yaw_axis, "hip_roll": hip + [-0.02, 0, -v.roll_below_m],
                  "hip_pitch": hip + [0, -0.01, 0], "knee": knee + [0, 0.015, 0], "ankle_pitch": ankle + [0, 0.01, 0],
                  "ankle_roll": ankle + foot_rot @ [0.01, 0, -v.ankle_gap_m]}
        masses = {
            "hip_yaw": (0.1, hip + [0, 0, 0.02], (0.04, 0.04, 0.04)),
            "hip_roll": (0.2, hip + [0.0, 0.01, 0.0], (0.05, 0.05, 0.05)),
            "hip_pitch": (0.9, hip + ph @ [0.01, 0.008, -0.4 * v.thigh_m], (0.06, 0.07, v.thigh_m)),
            "knee": (0.6, knee + ps @ ph @ [0.0, -0.005, -0.45 * v.shin_m], (0.05, 0.06, v.shin_m)),
            "ankle_pitch": (0.12, ankle + [0, 0, 0.005], (0.04, 0.04, 0.04)),
            "ankle_roll": (0.35, ankle + foot_rot @ [0.02, 0.0, -0.6 * v.sole_drop_m], (0.2, 0.1, 0.03)),
        }
        extra = np.array([[0, 1e-4, -2e-4], [1e-4, 0, 3e-4], [-2e-4, 3e-4, 0]])  # products of inertia
        parent = "trunk"
        for role in ROLES:
            link = f"{s}{role}_link"
            frame = w.frame(m_ @ points[role], v.rotated_frames)
            m, com, size = masses[role]
            inertia = m_ @ (_box_inertia(m, size) + m * 0.05 * extra) @ m_
            box = None
            if role == "ankle_roll" and v.with_collision:
                sole_centre = ankle + foot_rot @ [0.02, -v.sole_out_m, -v.sole_drop_m + 0.015]
                box = ((0.2, 0.11, 0.03), m_ @ sole_centre, m_ @ foot_rot @ m_)
            w.link(link, frame, m, m_ @ com, inertia, box, v.foot_mesh)
            name = f"{s}{role}"
            sign = rng.choice([-1.0, 1.0]) if v.reversed_axes else 1.0
            axis = sign * (-m_ @ axes[role] if side == "left" else axes[role])  # pseudovectors mirror as -M a
            lo, hi = (math.radians(d) for d in v.limits_deg[role])
            if sign < 0:  # the same range of motion (a mirrored leg at the same angle is the mirror image)
                lo, hi = -hi, -lo
            if role == v.drop_joint:
                w.joint(name, "fixed", parent, link)
            elif role in v.continuous:
                w.joint(name, "continuous", parent, link, axis)
            else:
                w.joint(name, "revolute", parent, link, axis, (lo, hi))
            parent = link
            if v.fixed_joints and role == "hip_pitch":
                mount = f"{s}thigh_mount"
                f = w.frame(m_ @ (hip + ph @ [0.0, 0.0, -0.5 * v.thigh_m]), v.rotated_frames)
                w.link(mount, f, 0.25, f[:3, 3] + [0.01, 0, 0], _box_inertia(0.25, (0.04, 0.04, 0.08)))
                w.joint(f"{s}thigh_mount_joint", "fixed", parent, mount)
                parent = mount
        sole = f"{s}sole"
        w.link(sole, w.frame(m_ @ (ankle + foot_rot @ [0, 0, -v.sole_drop_m]), v.rotated_frames))
        w.joint(f"{s}sole_joint", "fixed", parent, sole)
        if v.toe:
            toe = f"{s}toe"
            at = m_ @ (ankle + foot_rot @ [0.1, 0, -v.sole_drop_m + 0.01])
            w.link(toe, w.frame(at, v.rotated_frames), 0.05, at, _box_inertia(0.05, (0.05, 0.1, 0.02)),
                   ((0.05, 0.1, 0.03), at + [0, 0, -0.01], np.eye(3)))
            w.joint(f"{s}toe_joint", "revolute", parent, toe, [0, 1.0, 0], (-0.5, 0.5))
    if v.arms_and_head:
        for side, y in (("right", -1.0), ("left", 1.0)):
            s = f"{side[0]}_"
            sh = np.array([0.0, 0.11 * y, 0.22])
            w.link(f"{s}upper_arm", w.frame(sh, v.rotated_frames), 0.3, sh + [0, 0.01 * y, -0.08],
                   _box_inertia(0.3, (0.04, 0.04, 0.16)))
            w.joint(f"{s}shoulder_pitch", "revolute", "trunk", f"{s}upper_arm", [0, 1.0, 0], (-2.0, 2.0))
            el = sh + [0, 0, -0.16]
            w.link(f"{s}forearm", w.frame(el, v.rotated_frames), 0.2, el + [0.01, 0, -0.07],
                   _box_inertia(0.2, (0.03, 0.03, 0.14)))
            w.joint(f"{s}elbow", "revolute", f"{s}upper_arm", f"{s}forearm", [0, 1.0, 0], (-2.0, 0.1))
        w.link("head", w.frame([0, 0, 0.32], v.rotated_frames), 0.4, [0.01, 0, 0.36], _box_inertia(0.4, (0.1, 0.1, 0.1)))
        w.joint("neck_yaw", "revolute", "trunk", "head", [0, 0, 1.0], (-1.5, 1.5))
        w.link("camera", w.frame([0.05, 0, 0.36], v.rotated_frames), 0.05, [0.06, 0, 0.36],
               _box_inertia(0.05, (0.02, 0.03, 0.02)))
        w.joint("camera_joint", "fixed", "head", "camera")
    if v.loop:
        w.joints.append('  <joint name="loop" type="fixed"><parent link="r_sole"/><child link="trunk"/></joint>')
    return '<?xml version="1.0"?>\n<robot name="testbot">\n' + "\n".join(w.links + w.joints) + "\n</robot>\n"


__all__ = ["Variant", "humanoid_urdf", "ROLES"]
