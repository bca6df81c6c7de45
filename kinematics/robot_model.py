"""The whole robot as a rigid-body model: URDF generated from the profile, pinocchio model
built from that URDF, and vectorised numpy kinematics of the link masses.

Layout: a free-flyer pelvis carrying the upper body (torso, arms, head as fixed masses,
Table 5.1) and two 6-joint legs. Each leg joint sits at the D-H frame origin o_{i-1} of
Table 2.1 and turns about z_{i-1}, both read off the D-H chain at zero angles; URDF link
frames are parallel to the pelvis at zero angles, which is the frame the profile gives link
COMs and Table 5.2 inertias in. The leg FK of Eq. 2.9 and pinocchio's FK of this URDF are
independent computations of the same foot pose (the tests compare them).

Configuration order (pinocchio, nq = 19, nv = 18): free-flyer (x, y, z, qx, qy, qz, qw),
then the six joints of each leg in ``JOINTS`` order; pinocchio orders the legs as the URDF
parser meets them (left first), so always index through ``leg_q_index`` / ``leg_v_index``.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from functools import cached_property
from xml.sax.saxutils import escape

import numpy as np

from . import _kernels
from .leg_fk import zero_pose_frames
from .profile import JOINTS, LEGS, RobotProfile

PELVIS = "pelvis"


def quaternion_xyzw(R: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (x, y, z, w: pinocchio's order, w >= 0) of (..., 3, 3) rotations."""
    R = np.asarray(R, dtype=float)
    shape = R.shape[:-2]
    R = R.reshape(-1, 3, 3)
    tr = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    cand = np.stack([
        np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1], 1 + tr], 1),
        np.stack([1 + 2 * R[:, 0, 0] - tr, R[:, 0, 1] + R[:, 1, 0], R[:, 0, 2] + R[:, 2, 0], R[:, 2, 1] - R[:, 1, 2]], 1),
        np.stack([R[:, 0, 1] + R[:, 1, 0], 1 + 2 * R[:, 1, 1] - tr, R[:, 1, 2] + R[:, 2, 1], R[:, 0, 2] - R[:, 2, 0]], 1),
        np.stack([R[:, 0, 2] + R[:, 2, 0], R[:, 1, 2] + R[:, 2, 1], 1 + 2 * R[:, 2, 2] - tr, R[:, 1, 0] - R[:, 0, 1]], 1),
    ], 1)  # (N, 4 candidates, 4): each is 4 q_k times q, pick the largest-norm one (Shepperd)
    best = np.argmax(np.stack([tr, R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]], 1), axis=1)
    q = cand[np.arange(R.shape[0]), best]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return (q * np.where(q[:, 3:4] < 0, -1.0, 1.0)).reshape(shape + (4,))


def quaternion_wxyz(R: np.ndarray) -> np.ndarray:
    """(..., 4) the quaternions of :func:`quaternion_xyzw` in (w, x, y, z) order (viser's)."""
    return quaternion_xyzw(R)[..., [3, 0, 1, 2]]


def leg_frames_in_world(pelvis_in_world: np.ndarray, frames_in_hip: np.ndarray,
                        hip_origins_in_pelvis: np.ndarray) -> np.ndarray:
    """(2, N, F, 4, 4) world poses of leg frames: pelvis o T(hip origin) o frame in hip frame 0.

    pelvis_in_world: (N, 4, 4); frames_in_hip: (2, N, F, 4, 4) (the D-H frames 0..6 and the
    foot frame of :meth:`RobotModel.leg_frames`); hip_origins_in_pelvis: (2, 3) [m].
    """
    out = np.empty(frames_in_hip.shape)
    for leg in range(2):
        hip = np.eye(4)
        hip[:3, 3] = hip_origins_in_pelvis[leg]
        np.matmul((pelvis_in_world @ hip)[:, None], frames_in_hip[leg], out=out[leg])
    return out


def joint_name(leg: str, joint: str) -> str:
    return f"{leg}_{joint}"


def link_name(leg: str, index: int) -> str:
    """URDF link carried by joint ``index`` of ``leg`` (0..5)."""
    return f"{leg}_{JOINTS[index]}_link"


def foot_frame_name(leg: str) -> str:
    return f"{leg}_foot"


def _fmt(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.atleast_1d(v))


def urdf_from_profile(profile: RobotProfile) -> str:
    """URDF text of the whole robot (pelvis + upper body fixed masses + two legs)."""
    lines = ['<?xml version="1.0"?>', f'<robot name="{escape(profile.name)}">']

    def inertial(mass, com, inertia):
        (ixx, ixy, ixz), (_, iyy, iyz), (_, _, izz) = inertia
        return (
            f"    <inertial><origin xyz=\"{_fmt(com)}\" rpy=\"0 0 0\"/><mass value=\"{mass:.9g}\"/>"
            f"<inertia ixx=\"{ixx:.17g}\" ixy=\"{ixy:.17g}\" ixz=\"{ixz:.17g}\" iyy=\"{iyy:.17g}\" "
            f"iyz=\"{iyz:.17g}\" izz=\"{izz:.17g}\"/></inertial>"
        )

    lines.append(f'  <link name="{PELVIS}"/>')
    for body in profile.upper_bodies:
        lines.append(f'  <link name="{body.name}">')
        lines.append(inertial(body.mass_kg, [0, 0, 0], body.inertia_kg_m2))
        lines.append("  </link>")
        lines.append(
            f'  <joint name="{body.name}_mount" type="fixed"><parent link="{PELVIS}"/><child link="{body.name}"/>'
            f'<origin xyz="{_fmt(body.com_m)}" rpy="0 0 0"/></joint>'
        )
    lo, hi = profile.joint_min_rad, profile.joint_max_rad
    for leg in LEGS:
        zero = zero_pose_frames(profile, leg)  # (8, 4, 4) in frame 0
        bodies_on = {b.joint_index: b for b in profile.leg_bodies_of(leg)}
        hip = profile.hip_origin_in_pelvis(leg)
        parent, parent_origin = PELVIS, -hip  # position of the parent link frame in frame 0
        for i, joint in enumerate(JOINTS):
            origin = zero[i, :3, 3]  # o_{i-1}
            axis = zero[i, :3, 2]  # z_{i-1}
            child = link_name(leg, i)
            lines.append(f'  <link name="{child}">')
            body = bodies_on.get(i)
            if body is not None:
                lines.append(inertial(body.mass_kg, body.com_m - origin, body.inertia_kg_m2))
            lines.append("  </link>")
            act = profile.actuators[i]
            lines.append(
                f'  <joint name="{joint_name(leg, joint)}" type="revolute"><parent link="{parent}"/>'
                f'<child link="{child}"/><origin xyz="{_fmt(origin - parent_origin)}" rpy="0 0 0"/>'
                f'<axis xyz="{_fmt(axis)}"/><limit lower="{lo[i]:.9g}" upper="{hi[i]:.9g}" '
                f'effort="{act.max_torque_nm:.9g}" velocity="{act.max_speed_rad_s:.9g}"/></joint>'
            )
            parent, parent_origin = child, origin
        foot = zero[7]
        lines.append(f'  <link name="{foot_frame_name(leg)}"/>')
        lines.append(
            f'  <joint name="{leg}_sole" type="fixed"><parent link="{parent}"/><child link="{foot_frame_name(leg)}"/>'
            f'<origin xyz="{_fmt(foot[:3, 3] - parent_origin)}" rpy="0 0 0"/></joint>'
        )
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class MassPoints:
    """The concentrated masses of Fig. 5.1 in a vectorisable layout.

    leg_mass_kg: (L,) masses on each leg; leg_frame_index: (L,) index into the frames of
    :func:`leg_frames_in_hip` (the D-H frame the body rides on); leg_com_local: (2, L, 4)
    homogeneous COM in that frame, per leg (the left's mirrored); upper_mass_kg: (U,);
    upper_com_in_pelvis: (U, 3).
    """

    leg_mass_kg: np.ndarray
    leg_frame_index: np.ndarray
    leg_com_local: np.ndarray
    upper_mass_kg: np.ndarray
    upper_com_in_pelvis: np.ndarray

    @property
    def total_mass_kg(self) -> float:
        return float(2 * self.leg_mass_kg.sum() + self.upper_mass_kg.sum())


class RobotModel:
    """Profile + pinocchio model + precomputed mass layout. Build once, reuse."""

    def __init__(self, profile: RobotProfile, threads: int = 1):
        import pinocchio as pin

        self.threads = threads  # RNEA batch threads (pinocchio rneaInParallel); more threads stall when the other core is busy
        self._pool = None
        self._lock = threading.Lock()

        self.profile = profile
        self.urdf = urdf_from_profile(profile)
        self.model = pin.buildModelFromXML(self.urdf, pin.JointModelFreeFlyer())
        self.data = self.model.createData()
        self.foot_frame_ids = tuple(self.model.getFrameId(foot_frame_name(leg)) for leg in LEGS)
        self.leg_q_index = np.array(
            [[self.model.joints[self.model.getJointId(joint_name(leg, j))].idx_q for j in JOINTS] for leg in LEGS]
        )
        self.leg_v_index = np.array(
            [[self.model.joints[self.model.getJointId(joint_name(leg, j))].idx_v for j in JOINTS] for leg in LEGS]
        )
        self.leg_q_index_c = np.ascontiguousarray(self.leg_q_index, dtype=np.int64)  # for the kernels
        self.leg_v_index_c = np.ascontiguousarray(self.leg_v_index, dtype=np.int64)
        self._hip_y = profile.hip_y_m
        frame_index = np.array([b.joint_index + 1 for b in profile.leg_bodies])  # D-H frame i rides on joint i
        zeros = {leg: zero_pose_frames(profile, leg) for leg in LEGS}
        com_local = np.array([[np.linalg.inv(zeros[leg][k]) @ np.append(b.com_m, 1.0)
                               for k, b in zip(frame_index, profile.leg_bodies_of(leg))] for leg in LEGS])
        self.mass_points = MassPoints(
            leg_mass_kg=np.array([b.mass_kg for b in profile.leg_bodies]),
            leg_frame_index=frame_index,
            leg_com_local=com_local,
            upper_mass_kg=np.array([b.mass_kg for b in profile.upper_bodies]),
            upper_com_in_pelvis=np.array([b.com_m for b in profile.upper_bodies]),
        )

    # --- configuration ---------------------------------------------------------------
    def configuration(self, pelvis_in_world: np.ndarray, q_legs: np.ndarray,
                      quat_xyzw: np.ndarray | None = None) -> np.ndarray:
        """(N, nq) pinocchio configurations from (N, 4, 4) pelvis poses and (2, N, 6) angles.

        ``quat_xyzw`` may pass the pelvis orientation when the caller has it already.
        """
        n = pelvis_in_world.shape[0]
        q = np.zeros((n, self.model.nq))
        q[:, :3] = pelvis_in_world[:, :3, 3]
        q[:, 3:7] = quaternion_xyzw(pelvis_in_world[:, :3, :3]) if quat_xyzw is None else quat_xyzw
        for leg in range(2):
            q[:, self.leg_q_index[leg]] = q_legs[leg]
        return q

    # --- vectorised mass kinematics ------------------------------------------------------
    @cached_property
    def body_masses(self) -> np.ndarray:
        """(B,) masses in the order of :meth:`body_positions` [kg]."""
        mp = self.mass_points
        return np.concatenate([mp.leg_mass_kg, mp.leg_mass_kg, mp.upper_mass_kg])

    def center_of_mass(self, body_positions: np.ndarray) -> np.ndarray:
        """Eq. 5.1: (N, 3) mass-weighted mean of (N, B, 3) body positions [m]."""
        m = self.body_masses
        return np.einsum("b,nbi->ni", m, body_positions) / m.sum()

    def leg_frames(self, q_legs: np.ndarray) -> np.ndarray:
        """(2, N, 8, 4, 4) D-H frames of both legs in their hip frames (Eq. 2.1-2.9).

        Compiled loop form of :func:`leg_frames_in_hip` (the tests compare the two).
        """
        n = q_legs.shape[1]
        p = self.profile
        if p.legs_share_chain:  # one compiled pass for both legs
            out = np.empty((2 * n, 8, 4, 4))
            _kernels.dh_frames(p.dh_theta_offset_rad, p.dh_alpha_rad, p.dh_a_m, p.dh_d_m,
                               np.ascontiguousarray(p.foot_rotation), np.ascontiguousarray(q_legs.reshape(2 * n, 6)),
                               out)
            return out.reshape(2, n, 8, 4, 4)
        out = np.empty((2, n, 8, 4, 4))
        for k, leg in enumerate(LEGS):
            rows, foot = p.dh_rows_of(leg)
            rows = np.ascontiguousarray(rows.T)
            _kernels.dh_frames(rows[0], rows[1], rows[2], rows[3], np.ascontiguousarray(foot),
                               np.ascontiguousarray(q_legs[k]), out[k])
        return out

    def body_positions(self, pelvis_in_world: np.ndarray, leg_frames: np.ndarray) -> np.ndarray:
        """World positions of every concentrated mass, (N, B, 3) [m] (compiled).

        pelvis_in_world: (N, 4, 4); leg_frames: (2, N, 8, 4, 4) from :meth:`leg_frames`.
        B = 2 L + U ordered right-leg bodies, left-leg bodies, upper body.
        """
        mp = self.mass_points
        out = np.empty((pelvis_in_world.shape[0], len(self.body_masses), 3))
        _kernels.body_positions(np.ascontiguousarray(pelvis_in_world), self._hip_y, np.ascontiguousarray(leg_frames),
                                mp.leg_frame_index.astype(np.int64), np.ascontiguousarray(mp.leg_com_local),
                                np.ascontiguousarray(mp.upper_com_in_pelvis), out)
        return out

    # --- pinocchio ----------------------------------------------------------------------
    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """(N, nv) generalized forces by RNEA with no contact forces (pinocchio).

        The first six entries are the wrench the free-flyer would need (linear, angular,
        in the pelvis frame, about its origin): the ground must supply it through the feet.
        """
        import pinocchio as pin

        tau = np.zeros((self.model.nv, q.shape[0]), order="F")
        with self._lock:  # one pool (and its data) per model; the dashboard and the API share it
            if self._pool is None:
                self._pool = pin.ModelPool(self.model, self.threads)
            pin.rneaInParallel(self.threads, self._pool, np.asfortranarray(q.T), np.asfortranarray(v.T),
                               np.asfortranarray(a.T), tau)
        return tau.T
