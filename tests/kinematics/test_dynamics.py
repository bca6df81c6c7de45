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
from .references import body_positions_reference, contact_split, leg_joint_torques

G = 9.81


def random_rotations(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.stack([pin.Quaternion(w, x, y, z).toRotationMatrix() for w, x, y, z in q])


def gaitdeck_static_torques(profile, robot, pelvis, q_legs, share, cop=None):
    """The package's pipeline: RNEA (v = a = 0) -> ground wrench -> leg torques with each foot's
    share at its centre of pressure (``cop``; None: single support, at the ZMP)."""
    n = pelvis.shape[0]
    q = robot.configuration(pelvis, q_legs)
    tau = robot.inverse_dynamics(q, np.zeros((n, 18)), np.zeros((n, 18)))
    force, moment = ground_wrench(tau[:, :6], pelvis)
    moment_o = moment + np.cross(pelvis[:, :3, 3], force)
    if cop is None:
        cop = np.where(share[..., None] > 0, zmp_from_wrench(force, moment_o)[None], np.nan)
    tau_legs = np.stack([tau[:, robot.leg_v_index[leg]] for leg in range(2)])
    axes = np.empty((2, n, 6, 3))
    origins = np.empty((2, n, 6, 3))
    for li, leg in enumerate(LEGS):
        hip = np.eye(4)
        hip[:3, 3] = profile.hip_origin_in_pelvis(leg)
        world = pelvis[:, None] @ hip @ leg_frames_in_hip(profile, q_legs[li])  # (N, 8, 4, 4)
        axes[li] = world[:, :6, :3, 2]  # joint i + 1 turns about z of D-H frame i
        origins[li] = world[:, :6, :3, 3]
    torques = leg_joint_torques(tau_legs, axes, origins, force, moment_o, share, cop)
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


def _feet(profile, pelvis, q_legs):
    """(2, N, 4) x, y, z, yaw of each foot in the world (its frame's origin and heading)."""
    n = pelvis.shape[0]
    out = np.empty((2, n, 4))
    for li, leg in enumerate(LEGS):
        for k in range(n):
            f = foot_world(profile, pelvis[k], q_legs[li, k], leg)
            out[li, k] = [*f[:3, 3], np.arctan2(f[1, 0], f[0, 0])]
    return out


def test_double_support_static_balance(profile, robot, rng):
    """Both feet down: shares sum to 1, each foot's wrench is applied at its own centre of
    pressure, the two together balance gravity on the free flyer (J_R,base^T f_R + J_L,base^T f_L
    = G_base), and the joint torques equal G_joints - J_R^T f_R - J_L^T f_L with each foot's
    wrench expressed in its LOCAL frame (pinocchio), and the hand statics of each leg."""
    model, data = robot.model, robot.model.createData()
    n = 30
    pelvis, q_legs = random_static(profile, rng, n)
    pelvis[:, :3, :3] = np.eye(3)  # upright pelvis, feet roughly below
    q_legs[..., 1] *= 0.3
    com = robot.center_of_mass(body_positions_reference(robot, pelvis, robot.leg_frames(q_legs)))
    contact = np.ones((2, n), dtype=bool)
    share, cop = contact_split(com[:, :2], _feet(profile, pelvis, q_legs), profile.sole_corners_in_foot(), contact)
    np.testing.assert_allclose(share.sum(axis=0), 1.0, atol=1e-15)
    assert np.all((share >= 0) & (share <= 1))
    torques, force, moment = gaitdeck_static_torques(profile, robot, pelvis, q_legs, share, cop)
    moment_o = moment + np.cross(pelvis[:, :3, 3], force)
    for k in range(n):
        q = pin_configuration(model, pelvis[k], q_legs[:, k])
        Gq = pin.computeGeneralizedGravity(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        base = np.zeros(6)
        tau_ref = Gq[6:].copy()
        pbar = np.array([*(share[:, k, None] * cop[:, k]).sum(axis=0), 0.0])
        for li in range(2):
            fid = robot.foot_frame_ids[li]
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
            foot = data.oMf[fid]
            F = share[li, k] * force[k]
            p = np.array([*cop[li, k], 0.0])
            M_p = share[li, k] * (moment_o[k] - np.cross(pbar, force[k]))  # about its centre of pressure
            f_local = np.concatenate([foot.rotation.T @ F, foot.rotation.T @ (M_p + np.cross(p - foot.translation, F))])
            base += J[:, :6].T @ f_local
            tau_ref -= J[:, 6:].T @ f_local
            hand = hand_statics(model, data, q, LEGS[li], F, M_p, p)
            np.testing.assert_allclose(torques[li, k], hand, atol=1e-9)
        np.testing.assert_allclose(base, Gq[:6], atol=1e-9)  # the two feet together hold the robot
        for li in range(2):
            np.testing.assert_allclose(torques[li, k], tau_ref[robot.leg_v_index[li] - 6], atol=1e-9)


def test_symmetric_standing_pose(profile, robot):
    """Symmetric crouch, feet flat below the hips: each foot carries half, pitch torques are equal
    on both legs and roll/yaw torques are mirror images."""
    a = 0.4
    q_leg = np.array([0.0, 0.0, -a, 2 * a, -a, 0.0])
    q_legs = np.stack([q_leg[None], q_leg[None]])
    pelvis = np.eye(4)[None].copy()
    pelvis[0, 2, 3] = 0.6
    com = robot.center_of_mass(body_positions_reference(robot, pelvis, robot.leg_frames(q_legs)))
    share, cop = contact_split(com[:, :2], _feet(profile, pelvis, q_legs), profile.sole_corners_in_foot(),
                               np.ones((2, 1), dtype=bool))
    np.testing.assert_allclose(share[:, 0], [0.5, 0.5], atol=1e-12)
    torques, force, _ = gaitdeck_static_torques(profile, robot, pelvis, q_legs, share, cop)
    R, L = torques[0, 0], torques[1, 0]
    np.testing.assert_allclose(R[[2, 3, 4]], L[[2, 3, 4]], atol=1e-9)
    np.testing.assert_allclose(R[[0, 1, 5]], -L[[0, 1, 5]], atol=1e-9)
    # each foot's load under its own sole (the legs vertical: under its ankle): no roll torque;
    # at the ZMP between the feet, each ankle rolled the body's half weight 9 cm (5 N m)
    np.testing.assert_allclose(R[[1, 5]], 0.0, atol=0.05)
    # the flexed knee holds the body: non-zero, and the feet are flat (foot z axis vertical)
    assert abs(R[3]) > 1.0
    F = foot_world(profile, pelvis[0], q_leg, "right")
    np.testing.assert_allclose(F[:3, 2], [0, 0, 1], atol=1e-12)


# --------------------------------------------------------------------------- contact split

BOX = np.array([[0.1, 0.05], [-0.1, 0.05], [-0.1, -0.05], [0.1, -0.05]])  # a 0.2 x 0.1 m sole, centred
FEET = np.array([[[0.0, -0.1, 0.0, 0.0]], [[0.0, 0.1, 0.0, 0.0]]])  # side by side, 0.2 m apart


@pytest.mark.parametrize("zmp, expected, right, left", [
    ((0.0, -0.1), (1.0, 0.0), (0.0, -0.1), (0.0, 0.1)),  # under the right sole centre
    ((0.0, 0.1), (0.0, 1.0), (0.0, -0.1), (0.0, 0.1)),  # under the left
    ((0.0, 0.0), (0.5, 0.5), (0.0, -0.1), (0.0, 0.1)),  # halfway: each at its own centre
    ((0.05, -0.05), (0.75, 0.25), (0.05, -0.1), (0.05, 0.1)),  # off the line: both move forward
    ((0.3, -0.05), (0.75, 0.25), (0.1, -0.1), (0.1, 0.1)),  # beyond the toes: held at the edge
    ((0.0, -0.5), (1.0, 0.0), (0.0, -0.15), (0.0, 0.05)),  # beyond the right foot: all on it, at its edge
])
def test_contact_split_by_hand(zmp, expected, right, left):
    """Double support: shares by the ZMP's projection on the centre line, each centre of
    pressure its sole centre moved by the ZMP's offset from that line, inside its sole."""
    share, cop = contact_split(np.array([zmp]), FEET, BOX, np.ones((2, 1), dtype=bool))
    np.testing.assert_allclose(share[:, 0], expected, atol=1e-12)
    np.testing.assert_allclose(cop[:, 0], [right, left], atol=1e-12)


def test_the_split_keeps_the_zmp_where_it_can():
    """Inside the feet's reach the shares and centres of pressure put the ZMP where it is."""
    rng = np.random.default_rng(3)
    zmp = np.stack([rng.uniform(-0.08, 0.08, 200), rng.uniform(-0.14, 0.14, 200)], axis=1)
    feet = np.repeat(FEET, 200, axis=1)
    share, cop = contact_split(zmp, feet, BOX, np.ones((2, 200), dtype=bool))
    np.testing.assert_allclose((share[..., None] * cop).sum(axis=0), zmp, atol=1e-12)


def test_the_split_keeps_any_zmp_inside_the_feet_s_hull_with_each_pressure_in_its_sole(rng):
    """Staggered and turned feet (a step in double support), the ZMP anywhere in their hull:
    the shares and centres of pressure put it exactly where it is, each inside its own sole."""
    from gaitdeck.kinematics import _kernels
    from gaitdeck.kinematics.dynamics import sole_box

    n = 400
    feet = np.zeros((2, n, 4))
    feet[0, :, :2] = rng.uniform(-0.05, 0.05, (n, 2)) + (0.0, -0.1)
    feet[1, :, :2] = np.stack([rng.uniform(-0.25, 0.25, n), rng.uniform(0.05, 0.2, n)], axis=1)
    feet[..., 3] = rng.uniform(-0.6, 0.6, (2, n))
    lo, hi = BOX.min(axis=0), BOX.max(axis=0)
    local = rng.uniform(lo, hi, (2, n, 2))  # a point of each sole, and z between them
    c, s = np.cos(feet[..., 3]), np.sin(feet[..., 3])
    world = feet[..., :2] + np.stack([c * local[..., 0] - s * local[..., 1], s * local[..., 0] + c * local[..., 1]], -1)
    lam = rng.uniform(0, 1, n)[:, None]
    zmp = np.ascontiguousarray(lam * world[0] + (1 - lam) * world[1])
    corners, centers = np.empty((2, n, 4, 2)), np.empty((2, n, 2))
    soles = np.ascontiguousarray(np.stack([BOX, BOX]))
    _kernels.sole_corners(feet, soles, corners, centers)
    share, cop = np.empty((2, n)), np.empty((2, n, 2))
    _kernels.contact_split(zmp, feet, sole_box(soles), centers, np.ones((2, n), dtype=np.uint8), share, cop)
    np.testing.assert_allclose((share[..., None] * cop).sum(axis=0), zmp, atol=1e-12)
    assert share.min() >= 0.0 and share.max() <= 1.0
    d = cop - feet[..., :2]
    x, y = c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]
    assert (x >= lo[0] - 1e-12).all() and (x <= hi[0] + 1e-12).all()
    assert (y >= lo[1] - 1e-12).all() and (y <= hi[1] + 1e-12).all()


def test_contact_split_single_and_no_support(rng):
    """One foot down carries everything at the ZMP; no foot down carries nothing."""
    n = 50
    feet = np.concatenate([rng.normal(size=(2, n, 2)), np.zeros((2, n, 1)), rng.normal(size=(2, n, 1))], axis=2)
    zmp = rng.normal(size=(n, 2))
    contact = np.zeros((2, n), dtype=bool)
    contact[0, :20] = True
    contact[1, 20:40] = True
    share, cop = contact_split(zmp, feet, BOX, contact)
    np.testing.assert_array_equal(share[:, :20], [[1.0] * 20, [0.0] * 20])
    np.testing.assert_array_equal(share[:, 20:40], [[0.0] * 20, [1.0] * 20])
    np.testing.assert_array_equal(share[:, 40:], 0.0)
    np.testing.assert_array_equal(cop[0, :20], zmp[:20])
    assert np.isnan(cop[1, :20]).all() and np.isnan(cop[:, 40:]).all()
    assert contact.dtype == bool and contact.sum() == 40  # input untouched
