"""Speeds and accelerations at chosen instants, from a three-point stencil t - h, t, t + h that
follows one contact law: what the analysis uses wherever its sample grid cannot give them
independently of the sample rate.

The lift of a foot is clipped at the ground, so its speed jumps at lift-off and touchdown.
A central difference whose points straddle that instant smears the jump into an
acceleration spike of (lift speed) / h, and how much of it a sample sees depends on where
the samples fall: the ZMP and the margins near a support exchange would then depend on the
sample rate. Here every stencil point is evaluated with the contact of its centre: a foot
down at the centre stays on the ground (z = 0), a foot up follows its unclipped z sum, and
the walking frame follows the law of the centre's phase (:mod:`gait.world`: the stance foot
pinned, or the double support's hand-over in time), continued beyond the phase's ends. So
the stencil differentiates the smooth motion of the contact phase the centre belongs to,
with the step h whatever the sample spacing; at a phase's end it gives the limit from
inside the phase. (A touchdown's speed is checked on its own.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics import _kernels
from ..kinematics.dynamics import cross, ground_wrench
from ..kinematics.leg_ik import solve_legs_ik
from ..kinematics.profile import RobotProfile
from ..kinematics.robot_model import RobotModel
from ..kinematics.zmp import GRAVITY, zmp_from_wrench, zmp_lipm
from .trajectory import LEGS, feet_trajectory
from .world import WalkPlan, planar_compose

__all__ = ["StencilStates", "stencil_states"]


@dataclass(frozen=True)
class StencilStates:
    """The state at Q centre instants (SI; legs first where there is a leg axis).

    pelvis (Q, 4, 4), feet_world (2, Q, 4) x, y, z, yaw; bodies (Q, B, 3) and their
    accelerations; com (Q, 3) and its acceleration; pinocchio's qpin (Q, 19), vpin, apin
    (Q, 18); joint speeds dq and accelerations ddq (2, Q, 6); the three ZMPs (Q, 2): LIPM
    (Eq. 4.5), multi-mass (Eq. 4.3) and from the ground wrench (Eq. 4.1), that wrench
    (force, moment about the world origin, (Q, 6)) and the RNEA torques tau (Q, nv).
    """

    pelvis: np.ndarray
    feet_world: np.ndarray
    bodies: np.ndarray
    body_acc: np.ndarray
    com: np.ndarray
    com_acc: np.ndarray
    qpin: np.ndarray
    vpin: np.ndarray
    apin: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    zmp_lipm: np.ndarray
    zmp_multimass: np.ndarray
    zmp_exact: np.ndarray
    wrench_o: np.ndarray
    tau: np.ndarray


def stencil_states(profile: RobotProfile, model: RobotModel, plan: WalkPlan, centre_s: np.ndarray,
                   phase: np.ndarray, step_s: float) -> StencilStates:
    """The state at the instants ``centre_s`` (Q,) [s], each under the contact law of its
    ``phase`` (Q,) of ``plan`` (its feet down, its walking-frame law; the gait is
    ``plan.params``); step_s: h [s]."""
    params = plan.params
    count = centre_s.shape[0]
    times = (centre_s[:, None] + np.array([-step_s, 0.0, step_s])).ravel()  # (3Q,) t-h, t, t+h per centre
    feet = feet_trajectory(params, times)
    law = np.repeat(phase, 3)
    pos = feet.position_in_walk.copy()
    pos[..., 2] = np.where(plan.down[law].T, 0.0, feet.raw_lift)  # the centre's law at every point
    yaw = feet.yaw_in_walk
    planar_all = np.concatenate([pos[..., :2], yaw[..., None]], axis=2)
    walk = np.ascontiguousarray(plan.walk_at(times, phase=law, feet_in_walk=planar_all))
    pelvis = np.empty((3 * count, 4, 4))
    poses = np.empty((2, 3 * count, 4, 4))
    _kernels.pelvis_and_foot_poses(walk, np.ascontiguousarray(pos), np.ascontiguousarray(yaw), params.hip_height,
                                   params.torso_pitch, model._hip_y, pelvis, poses)
    q, _ = solve_legs_ik(profile, poses, np.mod(times, params.period_s), LEGS)
    q = np.ascontiguousarray(q)
    centre = slice(1, None, 3)  # the centres in the 3Q layout
    out = slice(0, None, 3)  # a stencil's result sits at its first point in a k = 1 difference of the layout
    qpin, vpin, apin, dq, ddq = (a[..., out, :] if a.ndim == 3 else a[out] for a in _kernels.rnea_inputs(
        pelvis, np.ascontiguousarray(walk[:, 2]), params.torso_pitch, q, model.leg_q_index_c, model.leg_v_index_c,
        1, step_s))
    bodies = model.body_positions(pelvis, model.leg_frames(q))
    body_acc = np.ascontiguousarray(((bodies[2::3] - 2 * bodies[1::3] + bodies[0::3]) / step_s ** 2))
    com_all = model.center_of_mass(bodies)
    com, com_acc = com_all[centre], (com_all[2::3] - 2 * com_all[1::3] + com_all[0::3]) / step_s ** 2
    zmp_m = np.empty((count, 2))  # Eq. 4.3
    _kernels.zmp_multimass(np.ascontiguousarray(bodies[centre]), body_acc, model.body_masses, GRAVITY, 0, zmp_m)
    vpin, apin, qpin = np.ascontiguousarray(vpin), np.ascontiguousarray(apin), np.ascontiguousarray(qpin)
    tau = model.inverse_dynamics(qpin, vpin, apin)
    pelvis_c = pelvis[centre]
    force, moment_p = ground_wrench(tau[:, :6], pelvis_c)
    wrench_o = np.concatenate([force, moment_p + cross(pelvis_c[:, :3, 3], force)], axis=1)
    planar = planar_compose(walk[centre][None], planar_all[:, centre])
    feet_world = np.concatenate([planar[..., :2], pos[:, centre, 2:3], planar[..., 2:3]], axis=2)
    return StencilStates(pelvis=pelvis_c, feet_world=np.ascontiguousarray(feet_world), bodies=bodies[centre],
                         body_acc=body_acc, com=com, com_acc=com_acc, qpin=qpin, vpin=vpin, apin=apin,
                         dq=np.ascontiguousarray(dq), ddq=np.ascontiguousarray(ddq),
                         zmp_lipm=zmp_lipm(com, com_acc), zmp_multimass=zmp_m,
                         zmp_exact=zmp_from_wrench(wrench_o[:, :3], wrench_o[:, 3:]), wrench_o=wrench_o, tau=tau)
