"""Whole-robot model (kinematics/robot_model.py): URDF, pinocchio model, mass kinematics.

References: pinocchio's own computations on the model built from the generated URDF
(pin.centerOfMass, frame placements, pin.rnea, pin.Quaternion) and Table 5.1's total mass.
The URDF itself is checked against the profile and the hand-known leg geometry.
"""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from gaitdeck.kinematics.leg_fk import leg_frames_in_hip
from gaitdeck.kinematics.profile import JOINTS, LEGS
from gaitdeck.kinematics.robot_model import leg_frames_in_world, quaternion_wxyz, quaternion_xyzw, urdf_from_profile

from .pinocchio_ref import pin_configuration
from .references import body_positions_reference


def random_rotations(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.stack([pin.Quaternion(w, x, y, z).toRotationMatrix() for w, x, y, z in q])


def random_state(profile, rng, n):
    """Random pelvis poses (N, 4, 4) and in-limit leg angles (2, N, 6)."""
    pelvis = np.tile(np.eye(4), (n, 1, 1))
    pelvis[:, :3, :3] = random_rotations(rng, n)
    pelvis[:, :3, 3] = rng.uniform(-1, 1, size=(n, 3))
    q_legs = rng.uniform(profile.joint_min_rad, profile.joint_max_rad, size=(2, n, 6))
    return pelvis, q_legs


# --------------------------------------------------------------------------- URDF and layout


def test_urdf_structure(profile):
    """12 revolute joints with the profile's limits/efforts; 6 fixed upper-body mounts and 2 soles."""
    root = ET.fromstring(urdf_from_profile(profile))
    joints = {j.get("name"): j for j in root.findall("joint")}
    revolute = [n for n, j in joints.items() if j.get("type") == "revolute"]
    assert sorted(revolute) == sorted(f"{leg}_{j}" for leg in LEGS for j in JOINTS)
    for leg in LEGS:
        for i, j in enumerate(JOINTS):
            lim = joints[f"{leg}_{j}"].find("limit")
            assert float(lim.get("lower")) == pytest.approx(profile.joint_min_rad[i], abs=1e-8)
            assert float(lim.get("upper")) == pytest.approx(profile.joint_max_rad[i], abs=1e-8)
            assert float(lim.get("effort")) == pytest.approx(profile.max_joint_torque_nm[i], rel=1e-8)
    fixed = sorted(n for n, j in joints.items() if j.get("type") == "fixed")
    assert fixed == sorted([f"{b.name}_mount" for b in profile.upper_bodies] + ["right_sole", "left_sole"])
    masses = sum(float(m.get("value")) for m in root.iter("mass"))
    assert masses == pytest.approx(12.139, abs=1e-9)


def test_urdf_joint_axes_and_origins_follow_the_leg(profile):
    """Joint axes z, x, y, y, y, x; hip at +/- hip_spacing/2; knee l3 below; ankle l4 below; sole l6 below."""
    root = ET.fromstring(urdf_from_profile(profile))
    joints = {j.get("name"): j for j in root.findall("joint")}
    axes = [[0, 0, 1], [1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 1, 0], [1, 0, 0]]
    steps = [None, [0, 0, 0], [0, 0, 0], [0, 0, -profile.l3], [0, 0, -profile.l4], [0, 0, 0]]
    for leg in LEGS:
        for i, j in enumerate(JOINTS):
            el = joints[f"{leg}_{j}"]
            np.testing.assert_allclose([float(v) for v in el.find("axis").get("xyz").split()], axes[i], atol=1e-12)
            xyz = [float(v) for v in el.find("origin").get("xyz").split()]
            expected = profile.hip_origin_in_pelvis(leg) if i == 0 else steps[i]
            np.testing.assert_allclose(xyz, expected, atol=1e-12)
        sole = [float(v) for v in joints[f"{leg}_sole"].find("origin").get("xyz").split()]
        np.testing.assert_allclose(sole, [0, 0, -profile.l6], atol=1e-12)


def test_model_dimensions_and_indices(robot):
    """Free flyer + 12 joints: nq = 19, nv = 18; leg index tables match the joint names."""
    m = robot.model
    assert (m.nq, m.nv) == (19, 18)
    for li, leg in enumerate(LEGS):
        for j, joint in enumerate(JOINTS):
            jm = m.joints[m.getJointId(f"{leg}_{joint}")]
            assert robot.leg_q_index[li, j] == jm.idx_q
            assert robot.leg_v_index[li, j] == jm.idx_v
    assert sorted(robot.leg_q_index.ravel()) == list(range(7, 19))
    assert sorted(robot.leg_v_index.ravel()) == list(range(6, 18))


def test_total_mass_is_table_5_1(profile, robot):
    """Total mass 12.139 kg (Table 5.1) in the profile, the mass points and pinocchio."""
    assert profile.total_mass_kg == pytest.approx(12.139, abs=1e-9)
    assert robot.body_masses.sum() == pytest.approx(12.139, abs=1e-9)
    assert robot.mass_points.total_mass_kg == pytest.approx(12.139, abs=1e-9)
    assert pin.computeTotalMass(robot.model) == pytest.approx(12.139, abs=1e-9)
    assert len(robot.body_masses) == 2 * len(profile.leg_bodies) + len(profile.upper_bodies)


def test_link_inertias_are_table_5_2(profile, robot):
    """The thigh/shin/foot links carry Table 5.2's diagonal inertia about their COM."""
    m = robot.model
    on = {b.joint_index: b for b in profile.leg_bodies}
    for leg in LEGS:
        for i, b in on.items():
            inertia = m.inertias[m.getJointId(f"{leg}_{JOINTS[i]}")]
            assert inertia.mass == pytest.approx(b.mass_kg, abs=1e-12)
            np.testing.assert_allclose(inertia.inertia, b.inertia_kg_m2, atol=1e-12)


def test_quaternions_keep_the_batch_shape_and_wxyz_is_xyzw_reordered(rng):
    R = np.array(list(random_rotations(rng, 24))).reshape(2, 3, 4, 3, 3)
    xyzw = quaternion_xyzw(R)
    assert xyzw.shape == (2, 3, 4, 4)
    np.testing.assert_array_equal(xyzw.reshape(-1, 4), quaternion_xyzw(R.reshape(-1, 3, 3)))
    np.testing.assert_array_equal(quaternion_wxyz(R), np.roll(xyzw, 1, axis=-1))
    assert quaternion_xyzw(np.eye(3)).tolist() == [0.0, 0.0, 0.0, 1.0]


def test_leg_frames_in_world_are_pelvis_then_hip_offset_then_frame(profile, robot, rng):
    n = 7
    pelvis = np.tile(np.eye(4), (n, 1, 1))
    pelvis[:, :3, :3] = np.array(list(random_rotations(rng, n)))
    pelvis[:, :3, 3] = rng.normal(size=(n, 3))
    frames = robot.leg_frames(rng.uniform(-0.5, 0.5, (2, n, 6)))
    hips = np.array([profile.hip_origin_in_pelvis(leg) for leg in LEGS])
    got = leg_frames_in_world(pelvis, frames, hips)
    for li in range(2):
        hip = np.eye(4)
        hip[:3, 3] = hips[li]
        np.testing.assert_allclose(got[li], np.einsum("nij,jk,nlkm->nlim", pelvis, hip, frames[li]), atol=1e-13)


# --------------------------------------------------------------------------- configuration


def test_quaternion_matches_pinocchio(rng):
    """quaternion_xyzw equals pinocchio's quaternion of the same rotation (up to sign), w >= 0,
    including 180 deg turns about each axis and near-180 deg turns (every Shepperd branch)."""
    R = list(random_rotations(rng, 500))
    for axis in np.eye(3):
        for ang in (math.pi, math.pi - 1e-7, 2.5, -2.9):
            R.append(pin.AngleAxis(ang, axis).toRotationMatrix())
    R.append(np.eye(3))
    R = np.array(R)
    got = quaternion_xyzw(R)
    assert np.all(got[:, 3] >= 0)
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-15)
    for k in range(len(R)):
        ref = pin.Quaternion(R[k]).coeffs()  # x, y, z, w
        sign = 1.0 if np.dot(ref, got[k]) >= 0 else -1.0
        np.testing.assert_allclose(got[k], sign * ref, atol=1e-12)
        np.testing.assert_allclose(pin.Quaternion(*np.roll(got[k], 1)).toRotationMatrix(), R[k], atol=1e-12)


def test_configuration_matches_pinocchio_layout(profile, robot, rng):
    """RobotModel.configuration gives the same rotation/translation/joint values as a pinocchio-built q."""
    pelvis, q_legs = random_state(profile, rng, 50)
    q = robot.configuration(pelvis, q_legs)
    assert q.shape == (50, 19)
    for k in range(50):
        ref = pin_configuration(robot.model, pelvis[k], q_legs[:, k])
        np.testing.assert_allclose(q[k, :3], ref[:3], atol=1e-15)
        np.testing.assert_allclose(q[k, 7:], ref[7:], atol=0)
        R = pin.Quaternion(q[k, 6], *q[k, 3:6]).toRotationMatrix()
        np.testing.assert_allclose(R, pelvis[k, :3, :3], atol=1e-12)


# --------------------------------------------------------------------------- mass kinematics


def test_leg_frames_equal_leg_frames_in_hip(profile, robot, rng):
    """RobotModel.leg_frames (both legs batched) equals leg_frames_in_hip per leg."""
    _, q_legs = random_state(profile, rng, 300)
    frames = robot.leg_frames(q_legs)
    assert frames.shape == (2, 300, 8, 4, 4)
    for leg in range(2):
        np.testing.assert_allclose(frames[leg], leg_frames_in_hip(profile, q_legs[leg]), atol=1e-14)


def test_body_positions_match_pinocchio_frames(profile, robot, rng):
    """Each concentrated mass sits where pinocchio puts it: the link frame's placement applied
    to the COM offset from that joint (zero-pose joint points 0, 0, 0, -l3, -l3-l4, -l3-l4)."""
    model = robot.model
    data = model.createData()
    joint_point = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, -profile.l3],
                            [0, 0, -profile.l3 - profile.l4], [0, 0, -profile.l3 - profile.l4]])
    pelvis, q_legs = random_state(profile, rng, 100)
    got = body_positions_reference(robot, pelvis, robot.leg_frames(q_legs))
    nl = len(profile.leg_bodies)
    for k in range(100):
        pin.forwardKinematics(model, data, pin_configuration(model, pelvis[k], q_legs[:, k]))
        pin.updateFramePlacements(model, data)
        for li, leg in enumerate(LEGS):
            for bi, b in enumerate(profile.leg_bodies):
                link = model.getFrameId(f"{leg}_{JOINTS[b.joint_index]}_link")
                ref = data.oMf[link].act(b.com_m - joint_point[b.joint_index])
                np.testing.assert_allclose(got[k, li * nl + bi], ref, atol=1e-12)
        for ui, b in enumerate(profile.upper_bodies):
            ref = data.oMf[model.getFrameId(b.name)].translation  # the upper-body link origin is its COM
            np.testing.assert_allclose(got[k, 2 * nl + ui], ref, atol=1e-12)


def test_body_positions_equal_the_numpy_reference(profile, robot, rng):
    """RobotModel.body_positions (compiled) gives the same layout and numbers as the numpy reference."""
    pelvis, q_legs = random_state(profile, rng, 200)
    frames = robot.leg_frames(q_legs)
    np.testing.assert_allclose(robot.body_positions(pelvis, frames), body_positions_reference(robot, pelvis, frames),
                               atol=1e-13)


def test_center_of_mass_matches_pinocchio(profile, robot, rng):
    """Eq. 5.1 on body_positions equals pin.centerOfMass within 1e-12 m (random pelvis and legs)."""
    model = robot.model
    data = model.createData()
    pelvis, q_legs = random_state(profile, rng, 300)
    q_legs[:, :50] = rng.uniform(-math.pi, math.pi, size=(2, 50, 6))  # any angles, not only in limits
    com = robot.center_of_mass(body_positions_reference(robot, pelvis, robot.leg_frames(q_legs)))
    assert com.shape == (300, 3)
    for k in range(300):
        ref = pin.centerOfMass(model, data, pin_configuration(model, pelvis[k], q_legs[:, k]))
        np.testing.assert_allclose(com[k], ref, atol=1e-12)


def test_center_of_mass_hand_value_at_zero_pose(profile, robot):
    """Straight legs, pelvis at the origin: COM = sum m_i c_i / M from the profile's COM table."""
    num = np.zeros(3)
    for leg in LEGS:
        for b in profile.leg_bodies:
            num += b.mass_kg * (b.com_m + profile.hip_origin_in_pelvis(leg))
    for b in profile.upper_bodies:
        num += b.mass_kg * b.com_m
    expected = num / 12.139
    com = robot.center_of_mass(body_positions_reference(robot, np.eye(4)[None], robot.leg_frames(np.zeros((2, 1, 6)))))
    np.testing.assert_allclose(com[0], expected, atol=1e-14)
    assert expected[1] == pytest.approx(0.0, abs=1e-15)  # left/right symmetric


# --------------------------------------------------------------------------- inverse dynamics


def test_inverse_dynamics_matches_pin_rnea(profile, robot, rng):
    """The batched inverse_dynamics equals pin.rnea sample by sample (random q, v, a)."""
    model = robot.model
    data = model.createData()
    n = 40
    pelvis, q_legs = random_state(profile, rng, n)
    q = np.stack([pin_configuration(model, pelvis[k], q_legs[:, k]) for k in range(n)])
    v = rng.normal(size=(n, model.nv))
    a = rng.normal(size=(n, model.nv))
    tau = robot.inverse_dynamics(q, v, a)
    assert tau.shape == (n, model.nv)
    for k in range(n):
        np.testing.assert_allclose(tau[k], pin.rnea(model, data, q[k], v[k], a[k]), atol=1e-10)


def test_static_inverse_dynamics_is_gravity(profile, robot, rng):
    """With v = a = 0, inverse_dynamics is pinocchio's generalized gravity; its base force holds up 12.139 kg."""
    model = robot.model
    data = model.createData()
    pelvis, q_legs = random_state(profile, rng, 10)
    q = np.stack([pin_configuration(model, pelvis[k], q_legs[:, k]) for k in range(10)])
    tau = robot.inverse_dynamics(q, np.zeros((10, 18)), np.zeros((10, 18)))
    for k in range(10):
        np.testing.assert_allclose(tau[k], pin.computeGeneralizedGravity(model, data, q[k]), atol=1e-10)
        world_force = pelvis[k, :3, :3] @ tau[k, :3]
        np.testing.assert_allclose(world_force, [0, 0, 12.139 * 9.81], atol=1e-9)


def test_left_leg_carries_the_mirror_of_the_right_legs_bodies(profile_dict, rng):
    """A thigh COM off the pitch plane and a foot with products of inertia: the left leg's are
    their mirror images, in the mass layout, in pinocchio's model and in its COM."""
    from gaitdeck.kinematics.profile import profile_from_dict
    from gaitdeck.kinematics.robot_model import RobotModel

    profile_dict["bodies"]["thigh"]["com"]["value"] = [0.01, -0.015, -0.12]
    profile_dict["bodies"]["foot"]["inertia"]["value"] = [0.0012, 0.0031, 0.0030, 0.0002, -0.0003, 0.0001]
    prof = profile_from_dict(profile_dict)
    robot = RobotModel(prof)
    m = robot.model
    flip = np.diag([1.0, -1.0, 1.0])
    right, left = (m.inertias[m.getJointId(f"{leg}_ankle_roll")] for leg in LEGS)
    np.testing.assert_allclose(left.inertia, flip @ right.inertia @ flip, atol=1e-15)
    assert right.inertia[0, 1] == pytest.approx(0.0002) and left.inertia[0, 1] == pytest.approx(-0.0002)
    # mirrored legs (yaw and roll negated on the left) under a symmetric upper body: COM y = 0
    q = rng.uniform(-0.3, 0.3, size=(20, 6))
    q_legs = np.stack([q, q * [-1, -1, 1, 1, 1, -1]])
    pelvis = np.tile(np.eye(4), (20, 1, 1))
    com = robot.center_of_mass(robot.body_positions(pelvis, robot.leg_frames(q_legs)))
    np.testing.assert_allclose(com[:, 1], 0.0, atol=1e-15)
    data = m.createData()
    for k in range(20):
        np.testing.assert_allclose(com[k], pin.centerOfMass(m, data, pin_configuration(m, pelvis[k], q_legs[:, k])),
                                   atol=1e-12)
    np.testing.assert_allclose(robot.body_positions(pelvis, robot.leg_frames(q_legs)),
                               body_positions_reference(robot, pelvis, robot.leg_frames(q_legs)), atol=1e-13)
