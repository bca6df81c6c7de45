"""Ground wrench, contact shares and joint torques (kinematics/dynamics.py).

Static poses are checked two independent ways:
- pinocchio: G = computeGeneralizedGravity, foot Jacobians J (LOCAL); the contact wrench f
  solves J_base^T f = G_base and the joint torques are G_joints - J_joints^T f;
- hand statics: a joint's torque balances the moments about its axis of the gravity of every
  body after it and of its foot's ground wrench.
"""


import numpy as np
import pinocchio as pin
import pytest

from gaitdeck.kinematics.dynamics import ground_wrench
from gaitdeck.kinematics.leg_fk import foot_pose_in_hip, leg_frames_in_hip
from gaitdeck.kinematics.profile import JOINTS, LEGS
from gaitdeck.kinematics.zmp import zmp_from_wrench

from .pinocchio_ref import pin_configuration
from .references import body_positions_reference, contact_shares, leg_joint_torques

G = 9.81


def random_rotations(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.stack([pin.Quaternion(w, x, y, z).toRotationMatrix() for w, x, y, z in q])


def gaitdeck_static_torques(profile, robot, pelvis, q_legs, share):
    """The package's pipeline: RNEA (v = a = 0) -> ground wrench -> leg torques with the shares."""
    n = pelvis.shape[0]
    q = robot.configuration(pelvis, q_legs)
    tau = robot.inverse_dynamics(q, np.zeros((n, 18)), np.zeros((n, 18)))
    force, moment = ground_wrench(tau[:, :6], pelvis)
    tau_legs = np.stack([tau[:, robot.leg_v_index[leg]] for leg in range(2)])
    axes = np.empty((2, n, 6, 3))
    origins = np.empty((2, n, 6, 3))
    for li, leg in enumerate(LEGS):
        hip = np.eye(4)
        hip[:3, 3] = profile.hip_origin_in_pelvis(leg)
        world = pelvis[:, None] @ hip @ leg_frames_in_hip(profile, q_legs[li])  # (N, 8, 4, 4)
        axes[li] = world[:, :6, :3, 2]  # joint i + 1 turns about z of D-H frame i
        origins[li] = world[:, :6, :3, 3]
    torques = leg_joint_torques(tau_legs, axes, origins, force, moment, pelvis[:, :3, 3], share)
    return torques, force, moment


def foot_world(profile, pelvis, q_leg, leg):
    hip = np.eye(4)
    hip[:3, 3] = profile.hip_origin_in_pelvis(leg)
    return pelvis @ hip @ foot_pose_in_hip(profile, q_leg[None])[0]


def random_static(profile, rng, n):
    pelvis = np.tile(np.eye(4), (n, 1, 1))
    pelvis[:, :3, :3] = random_rotations(rng, n)
    pelvis[:, :3, 3] = rng.uniform(-0.5, 0.5, size=(n, 3))
    q_legs = rng.uniform(profile.joint_min_rad, profile.joint_max_rad, size=(2, n, 6))
    return pelvis, q_legs


def hand_statics(model, data, q, leg, foot_force, foot_moment_about, about_point):
    """Torques of one leg's joints from statics of the chain after each joint.

    tau_j = -u_j . [ sum_{bodies after j} (c_b - o_j) x m_b g  +  M_ground(o_j) ],
    with M_ground(o_j) = M(about_point) + (about_point - o_j) x F.
    """
    pin.forwardKinematics(model, data, q)
    pin.computeJointJacobians(model, data, q)
    gvec = np.array([0.0, 0.0, -G])
    ids = [model.getJointId(f"{leg}_{j}") for j in JOINTS]
    out = np.empty(6)
    for j, jid in enumerate(ids):
        o = data.oMi[jid].translation
        u = pin.getJointJacobian(model, data, jid, pin.WORLD)[3:, model.joints[jid].idx_v]
        moment = foot_moment_about + np.cross(about_point - o, foot_force)
        for kid in ids[j:]:
            inertia = model.inertias[kid]
            c = data.oMi[kid].act(inertia.lever)
            moment = moment + np.cross(c - o, inertia.mass * gvec)
        out[j] = -u @ moment
    return out


# --------------------------------------------------------------------------- ground wrench


def test_static_ground_wrench_holds_up_the_weight(profile, robot, rng):
    """Static: ground force = (0, 0, M g); its moment about the pelvis = (COM - pelvis) x F (pin COM)."""
    model, data = robot.model, robot.model.createData()
    pelvis, q_legs = random_static(profile, rng, 20)
    q = robot.configuration(pelvis, q_legs)
    tau = robot.inverse_dynamics(q, np.zeros((20, 18)), np.zeros((20, 18)))
    force, moment = ground_wrench(tau[:, :6], pelvis)
    for k in range(20):
        com = pin.centerOfMass(model, data, pin_configuration(model, pelvis[k], q_legs[:, k]))
        F = np.array([0.0, 0.0, 12.139 * G])
        np.testing.assert_allclose(force[k], F, atol=1e-9)
        np.testing.assert_allclose(moment[k], np.cross(com - pelvis[k, :3, 3], F), atol=1e-9)
    # the ZMP of a static robot is the ground projection of its COM
    zmp = zmp_from_wrench(force, moment + np.cross(pelvis[:, :3, 3], force))
    com = robot.center_of_mass(body_positions_reference(robot, pelvis, robot.leg_frames(q_legs)))
    np.testing.assert_allclose(zmp, com[:, :2], atol=1e-12)


def test_ground_wrench_rotates_base_wrench_to_world(rng):
    """ground_wrench is R f and R m of the pelvis-frame base wrench (hand rotation)."""
    R = random_rotations(rng, 10)
    pelvis = np.tile(np.eye(4), (10, 1, 1))
    pelvis[:, :3, :3] = R
    base = rng.normal(size=(10, 6))
    f, m = ground_wrench(base, pelvis)
    for k in range(10):
        np.testing.assert_allclose(f[k], R[k] @ base[k, :3], atol=1e-14)
        np.testing.assert_allclose(m[k], R[k] @ base[k, 3:], atol=1e-14)


# --------------------------------------------------------------------------- single support


def test_single_support_torques_equal_pinocchio_gravity_torques(profile, robot, rng):
    """Right foot alone in contact, random static poses: the pipeline's torques equal
    G_joints - J_joints^T f with J_base^T f = G_base (pinocchio, LOCAL foot Jacobian)."""
    model, data = robot.model, robot.model.createData()
    n = 40
    pelvis, q_legs = random_static(profile, rng, n)
    share = np.array([np.ones(n), np.zeros(n)])
    torques, force, moment = gaitdeck_static_torques(profile, robot, pelvis, q_legs, share)
    fid = robot.foot_frame_ids[0]
    for k in range(n):
        q = pin_configuration(model, pelvis[k], q_legs[:, k])
        Gq = pin.computeGeneralizedGravity(model, data, q)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
        f = np.linalg.solve(J[:, :6].T, Gq[:6])
        tau_ref = Gq[6:] - J[:, 6:].T @ f
        for li in range(2):
            np.testing.assert_allclose(torques[li, k], tau_ref[robot.leg_v_index[li] - 6], atol=1e-9,
                                       err_msg=f"{LEGS[li]} leg, sample {k}")
        # the same contact wrench, seen in the world about the pelvis
        foot = data.oMf[fid]
        F = foot.rotation @ f[:3]
        np.testing.assert_allclose(F, force[k], atol=1e-9)
        M = foot.rotation @ f[3:] + np.cross(foot.translation - pelvis[k, :3, 3], F)
        np.testing.assert_allclose(M, moment[k], atol=1e-9)
        # and by hand statics of the stance leg
        hand = hand_statics(model, data, q, "right", force[k], moment[k], pelvis[k, :3, 3])
        np.testing.assert_allclose(torques[0, k], hand, atol=1e-9)


def test_left_single_support(profile, robot, rng):
    """Left foot alone: same check with the left foot Jacobian (share = (0, 1))."""
    model, data = robot.model, robot.model.createData()
    n = 15
    pelvis, q_legs = random_static(profile, rng, n)
    share = np.array([np.zeros(n), np.ones(n)])
    torques, _, _ = gaitdeck_static_torques(profile, robot, pelvis, q_legs, share)
    fid = robot.foot_frame_ids[1]
    for k in range(n):
        q = pin_configuration(model, pelvis[k], q_legs[:, k])
        Gq = pin.computeGeneralizedGravity(model, data, q)
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
        tau_ref = Gq[6:] - J[:, 6:].T @ np.linalg.solve(J[:, :6].T, Gq[:6])
        for li in range(2):
            np.testing.assert_allclose(torques[li, k], tau_ref[robot.leg_v_index[li] - 6], atol=1e-9)


# --------------------------------------------------------------------------- double support


def _sole_centres(profile, pelvis, q_legs):
    n = pelvis.shape[0]
    out = np.empty((2, n, 2))
    c = np.array([*profile.sole_center_offset_m, 0.0, 1.0])
    for li, leg in enumerate(LEGS):
        for k in range(n):
            out[li, k] = (foot_world(profile, pelvis[k], q_legs[li, k], leg) @ c)[:2]
    return out


def test_double_support_static_balance(profile, robot, rng):
    """Both feet down: shares sum to 1, the two feet's wrenches together balance gravity on the
    free flyer (J_R,base^T f_R + J_L,base^T f_L = G_base), and the joint torques equal
    G_joints - J_R^T f_R - J_L^T f_L with each foot's share expressed in its LOCAL frame."""
    model, data = robot.model, robot.model.createData()
    n = 30
    pelvis, q_legs = random_static(profile, rng, n)
    pelvis[:, :3, :3] = np.eye(3)  # upright pelvis, feet roughly below
    q_legs[..., 1] *= 0.3
    com = robot.center_of_mass(body_positions_reference(robot, pelvis, robot.leg_frames(q_legs)))
    centres = _sole_centres(profile, pelvis, q_legs)
    contact = np.ones((2, n), dtype=bool)
    share = contact_shares(com[:, :2], centres, contact)
    np.testing.assert_allclose(share.sum(axis=0), 1.0, atol=1e-15)
    assert np.all((share >= 0) & (share <= 1))
    torques, force, moment = gaitdeck_static_torques(profile, robot, pelvis, q_legs, share)
    for k in range(n):
        q = pin_configuration(model, pelvis[k], q_legs[:, k])
        Gq = pin.computeGeneralizedGravity(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        base = np.zeros(6)
        tau_ref = Gq[6:].copy()
        total_force = np.zeros(3)
        for li in range(2):
            fid = robot.foot_frame_ids[li]
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
            foot = data.oMf[fid]
            F = share[li, k] * force[k]
            M_pelvis = share[li, k] * moment[k]
            f_local = np.concatenate([foot.rotation.T @ F,
                                      foot.rotation.T @ (M_pelvis + np.cross(pelvis[k, :3, 3] - foot.translation, F))])
            base += J[:, :6].T @ f_local
            tau_ref -= J[:, 6:].T @ f_local
            total_force += F
        np.testing.assert_allclose(base, Gq[:6], atol=1e-9)  # the two feet together hold the robot
        np.testing.assert_allclose(total_force, [0, 0, 12.139 * G], atol=1e-9)
        for li in range(2):
            np.testing.assert_allclose(torques[li, k], tau_ref[robot.leg_v_index[li] - 6], atol=1e-9)
            hand = hand_statics(model, data, q, LEGS[li], share[li, k] * force[k], share[li, k] * moment[k],
                                pelvis[k, :3, 3])
            np.testing.assert_allclose(torques[li, k], hand, atol=1e-9)


def test_symmetric_standing_pose(profile, robot):
    """Symmetric crouch, feet flat below the hips: each foot carries half, pitch torques are equal
    on both legs and roll/yaw torques are mirror images."""
    a = 0.4
    q_leg = np.array([0.0, 0.0, -a, 2 * a, -a, 0.0])
    q_legs = np.stack([q_leg[None], q_leg[None]])
    pelvis = np.eye(4)[None].copy()
    pelvis[0, 2, 3] = 0.6
    com = robot.center_of_mass(body_positions_reference(robot, pelvis, robot.leg_frames(q_legs)))
    centres = _sole_centres(profile, pelvis, q_legs)
    share = contact_shares(com[:, :2], centres, np.ones((2, 1), dtype=bool))
    np.testing.assert_allclose(share[:, 0], [0.5, 0.5], atol=1e-12)
    torques, force, _ = gaitdeck_static_torques(profile, robot, pelvis, q_legs, share)
    R, L = torques[0, 0], torques[1, 0]
    np.testing.assert_allclose(R[[2, 3, 4]], L[[2, 3, 4]], atol=1e-9)
    np.testing.assert_allclose(R[[0, 1, 5]], -L[[0, 1, 5]], atol=1e-9)
    # the flexed knee holds the body: non-zero, and the feet are flat (foot z axis vertical)
    assert abs(R[3]) > 1.0
    F = foot_world(profile, pelvis[0], q_leg, "right")
    np.testing.assert_allclose(F[:3, 2], [0, 0, 1], atol=1e-12)


# --------------------------------------------------------------------------- contact shares


@pytest.mark.parametrize("zmp, expected", [
    ((0.0, -0.1), (1.0, 0.0)),  # under the right sole centre
    ((0.0, 0.1), (0.0, 1.0)),  # under the left
    ((0.0, 0.0), (0.5, 0.5)),  # halfway
    ((0.3, -0.05), (0.75, 0.25)),  # off the line: its projection counts
    ((0.0, -0.5), (1.0, 0.0)),  # beyond the right foot: clipped
    ((0.0, 0.9), (0.0, 1.0)),
])
def test_contact_shares_linear_rule(zmp, expected):
    """Double support: share = projection of the ZMP on the centre line, clipped to [0, 1] (hand values)."""
    centres = np.array([[[0.0, -0.1]], [[0.0, 0.1]]])
    share = contact_shares(np.array([zmp]), centres, np.ones((2, 1), dtype=bool))
    np.testing.assert_allclose(share[:, 0], expected, atol=1e-12)


def test_contact_shares_single_and_no_support(rng):
    """One foot down carries everything wherever the ZMP is; no foot down carries nothing."""
    n = 50
    centres = rng.normal(size=(2, n, 2))
    zmp = rng.normal(size=(n, 2))
    contact = np.zeros((2, n), dtype=bool)
    contact[0, :20] = True
    contact[1, 20:40] = True
    share = contact_shares(zmp, centres, contact)
    np.testing.assert_array_equal(share[:, :20], [[1.0] * 20, [0.0] * 20])
    np.testing.assert_array_equal(share[:, 20:40], [[0.0] * 20, [1.0] * 20])
    np.testing.assert_array_equal(share[:, 40:], 0.0)
    assert contact.dtype == bool and contact.sum() == 40  # input untouched


def test_contact_shares_random_double_support(rng):
    """Random double support: shares sum to 1 and equal the clipped projection computed here."""
    n = 500
    centres = rng.normal(size=(2, n, 2))
    zmp = rng.normal(size=(n, 2))
    share = contact_shares(zmp, centres, np.ones((2, n), dtype=bool))
    np.testing.assert_allclose(share.sum(axis=0), 1.0, atol=1e-15)
    d = centres[0] - centres[1]
    lam = np.clip(np.sum((zmp - centres[1]) * d, axis=1) / np.sum(d * d, axis=1), 0, 1)
    np.testing.assert_allclose(share[0], lam, atol=1e-12)


@pytest.mark.parametrize("coincident", [False, True], ids=["distinct_centres", "coincident_centres"])
def test_contact_shares_do_not_depend_on_leg_labels(rng, coincident):
    """Swapping the two feet (centres and contact) swaps the shares: the rule favours neither leg,
    also when the two sole centres coincide (no line to project on)."""
    n = 20
    centres = rng.normal(size=(2, n, 2))
    if coincident:
        centres[1] = centres[0]
    zmp = rng.normal(size=(n, 2))
    contact = np.ones((2, n), dtype=bool)
    a = contact_shares(zmp, centres, contact)
    b = contact_shares(zmp, centres[::-1].copy(), contact[::-1].copy())
    np.testing.assert_allclose(a, b[::-1], atol=1e-12)
    np.testing.assert_allclose(a.sum(axis=0), 1.0, atol=1e-15)


# --------------------------------------------------------------------------- leg_joint_torques


def test_leg_joint_torques_hand_case():
    """One joint about world x at the origin, 10 N down applied at (0, 1, 0): tau = -u . (r x F) = 10 N m."""
    tau_legs = np.zeros((2, 1, 6))
    axes = np.zeros((2, 1, 6, 3))
    axes[..., 0] = 1.0
    origins = np.zeros((2, 1, 6, 3))
    force = np.array([[0.0, 0.0, -10.0]])
    pelvis_pos = np.array([[0.0, 1.0, 0.0]])
    moment = np.zeros((1, 3))
    share = np.array([[1.0], [0.0]])
    out = leg_joint_torques(tau_legs, axes, origins, force, moment, pelvis_pos, share)
    # moment about the origin of F at (0, 1, 0): (0, 1, 0) x (0, 0, -10) = (-10, 0, 0)
    np.testing.assert_allclose(out[0, 0], 10.0, atol=1e-15)
    np.testing.assert_allclose(out[1, 0], 0.0, atol=0)
    moment = np.array([[2.0, 0.0, 0.0]])
    out = leg_joint_torques(tau_legs + 1.0, axes, origins, force, moment, pelvis_pos, share)
    np.testing.assert_allclose(out[0, 0], 1.0 + 10.0 - 2.0, atol=1e-15)
    np.testing.assert_allclose(out[1, 0], 1.0, atol=0)
