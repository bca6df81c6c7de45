"""Leg forward kinematics (kinematics/leg_fk.py, Eq. 2.1-2.9).

Compared against (a) the explicit matrices the text prints (Eq. 2.2-2.8), (b) a hand-written
URDF-style chain (product of rotations about fixed axes z, x, y, y, y, x through points on a
straight vertical leg) and (c) pinocchio's FK of the URDF generated from the profile.
"""

import math

import numpy as np
import pinocchio as pin
import pytest

from gaitdeck.kinematics.leg_fk import dh_transforms, foot_pose_in_hip, leg_frames_in_hip, zero_pose_frames
from gaitdeck.kinematics.profile import JOINTS, LEGS


def random_rotations(rng, n):
    """(n, 3, 3) uniformly random rotations (normalised Gaussian quaternions)."""
    w, x, y, z = rng.normal(size=(4, n))
    s = np.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / s, x / s, y / s, z / s
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def rodrigues(axis, angle):
    """(N, 3, 3) rotation by angle (N,) about a fixed unit axis (3,)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]], dtype=float)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def hand_chain(profile, q):
    """URDF-style chain written from the leg's geometry, not from the D-H table.

    Joint axes (zero pose, hip frame 0): hip yaw z, hip roll x, hip pitch y, knee y,
    ankle pitch y, ankle roll x. Hip joints at the origin, the knee l3 below it, both ankle
    joints l3 + l4 below it, the sole l6 below the ankle with axes parallel to frame 0.
    Returns (foot poses (N, 4, 4), joint origins (N, 6, 3), joint axes (N, 6, 3)) in frame 0.
    """
    l3, l4, l6 = profile.l3, profile.l4, profile.l6
    axes = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 1, 0], [1, 0, 0]], dtype=float)
    points = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, -l3], [0, 0, -l3 - l4], [0, 0, -l3 - l4]])
    n = q.shape[0]
    T = np.tile(np.eye(4), (n, 1, 1))
    origins, dirs = np.empty((n, 6, 3)), np.empty((n, 6, 3))
    for i in range(6):
        origins[:, i] = T[:, :3, :3] @ points[i] + T[:, :3, 3]  # the joint's point moved by joints before
        dirs[:, i] = T[:, :3, :3] @ axes[i]
        step = np.tile(np.eye(4), (n, 1, 1))
        R = rodrigues(axes[i], q[:, i])
        step[:, :3, :3] = R
        step[:, :3, 3] = points[i] - R @ points[i]  # rotation about a line through points[i]
        T = T @ step
    sole = np.eye(4)
    sole[2, 3] = -(l3 + l4 + l6)
    return T @ sole, origins, dirs


def random_q(profile, rng, n, margin=0.0):
    lo, hi = profile.joint_min_rad + margin, profile.joint_max_rad - margin
    return rng.uniform(lo, hi, size=(n, 6))


# --------------------------------------------------------------------------- Eq. 2.1-2.8


def test_dh_matrices_equal_eq_2_2_to_2_7(profile, rng):
    """Each D-H row gives the matrix printed in Eq. 2.2-2.7 (typed in from the text)."""
    th = rng.uniform(-math.pi, math.pi, size=(50, 6))
    H = dh_transforms(th + profile.dh_theta_offset_rad, profile.dh_alpha_rad, profile.dh_a_m, profile.dh_d_m)
    l3, l4, l6 = profile.l3, profile.l4, profile.l6
    s, c = np.sin(th), np.cos(th)
    z, o = np.zeros(50), np.ones(50)

    def m(rows):
        return np.stack([np.stack(r, -1) for r in rows] + [np.stack([z, z, z, o], -1)], -2)

    expected = [
        m([[-s[:, 0], z, c[:, 0], z], [c[:, 0], z, s[:, 0], z], [z, o, z, z]]),  # Eq. 2.2
        m([[s[:, 1], z, c[:, 1], z], [-c[:, 1], z, s[:, 1], z], [z, -o, z, z]]),  # Eq. 2.3
        m([[c[:, 2], -s[:, 2], z, l3 * c[:, 2]], [s[:, 2], c[:, 2], z, l3 * s[:, 2]], [z, z, o, z]]),  # Eq. 2.4
        m([[c[:, 3], -s[:, 3], z, l4 * c[:, 3]], [s[:, 3], c[:, 3], z, l4 * s[:, 3]], [z, z, o, z]]),  # Eq. 2.5
        m([[c[:, 4], z, s[:, 4], z], [s[:, 4], z, -c[:, 4], z], [z, o, z, z]]),  # Eq. 2.6
        m([[c[:, 5], -s[:, 5], z, l6 * c[:, 5]], [s[:, 5], c[:, 5], z, l6 * s[:, 5]], [z, z, o, z]]),  # Eq. 2.7
    ]
    for i in range(6):
        np.testing.assert_allclose(H[:, i], expected[i], atol=1e-15, err_msg=f"row {i + 1}")


def test_zero_pose_is_straight_leg(profile):
    """At q = 0 the sole is l3 + l4 + l6 straight below the hip with axes parallel to frame 0."""
    F = foot_pose_in_hip(profile, np.zeros((1, 6)))[0]
    np.testing.assert_allclose(F[:3, :3], np.eye(3), atol=1e-15)
    np.testing.assert_allclose(F[:3, 3], [0, 0, -(profile.l3 + profile.l4 + profile.l6)], atol=1e-15)
    frames = zero_pose_frames(profile)
    np.testing.assert_allclose(frames[7], F, atol=1e-15)
    # joint axes z, x, y, y, y, x (joint i + 1 about z of frame i)
    np.testing.assert_allclose(frames[:6, :3, 2], [[0, 0, 1], [1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 1, 0], [1, 0, 0]],
                               atol=1e-15)


def test_sign_conventions_of_table_2_1(profile):
    """Hip pitch + swings the foot backward (-x), hip roll + moves it to +y, knee + flexes."""
    def sole(q):
        return foot_pose_in_hip(profile, np.array([q], dtype=float))[0, :3, 3]

    assert sole([0, 0, 0.3, 0, 0, 0])[0] < -0.1
    assert sole([0, 0.2, 0, 0, 0, 0])[1] > 0.1
    bent = sole([0, 0, 0, 0.5, 0, 0])
    assert bent[0] < 0 and bent[2] > -(profile.l3 + profile.l4 + profile.l6)


# --------------------------------------------------------------------------- hand-written chain


def test_fk_matches_hand_written_chain(profile, rng):
    """Eq. 2.9 equals the hand-written fixed-axis chain on random (also out-of-limit) angles."""
    q = np.concatenate([random_q(profile, rng, 2000), rng.uniform(-math.pi, math.pi, size=(2000, 6))])
    F = foot_pose_in_hip(profile, q)
    H, _, _ = hand_chain(profile, q)
    np.testing.assert_allclose(F, H, atol=1e-14)


def test_leg_frames_match_hand_chain_axes_and_origins(profile, rng):
    """leg_frames_in_hip: frame i's origin and z axis are joint i + 1's point and axis; frame 7 is the foot."""
    q = random_q(profile, rng, 500)
    frames = leg_frames_in_hip(profile, q)
    assert frames.shape == (500, 8, 4, 4)
    H, origins, axes = hand_chain(profile, q)
    np.testing.assert_allclose(frames[:, 0], np.broadcast_to(np.eye(4), (500, 4, 4)), atol=0)
    np.testing.assert_allclose(frames[:, :6, :3, 3], origins, atol=1e-14)
    np.testing.assert_allclose(frames[:, :6, :3, 2], axes, atol=1e-14)
    np.testing.assert_allclose(frames[:, 7], H, atol=1e-14)
    np.testing.assert_allclose(frames[:, 7], foot_pose_in_hip(profile, q), atol=1e-15)
    # every frame is a proper rigid transform
    R = frames[..., :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)


# --------------------------------------------------------------------------- pinocchio


def test_fk_matches_pinocchio_with_random_pelvis(profile, robot, rng):
    """pelvis @ hip offset @ Eq. 2.9 equals pinocchio's placement of each foot frame (URDF model)."""
    model = robot.model
    data = model.createData()
    n = 200
    Rp = random_rotations(rng, n)
    pp = rng.uniform(-1, 1, size=(n, 3))
    q_legs = np.stack([random_q(profile, rng, n), random_q(profile, rng, n)])
    q_legs[:, : n // 2] = rng.uniform(-math.pi, math.pi, size=(2, n // 2, 6))  # beyond the limits too
    for k in range(n):
        q = np.zeros(model.nq)
        q[:7] = pin.SE3ToXYZQUAT(pin.SE3(Rp[k], pp[k]))
        for li, leg in enumerate(LEGS):
            for j in range(6):
                jid = model.getJointId(f"{leg}_{JOINTS[j]}")
                q[model.joints[jid].idx_q] = q_legs[li, k, j]
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        pelvis = np.eye(4)
        pelvis[:3, :3], pelvis[:3, 3] = Rp[k], pp[k]
        for li, leg in enumerate(LEGS):
            hip = np.eye(4)
            hip[:3, 3] = profile.hip_origin_in_pelvis(leg)
            expected = pelvis @ hip @ foot_pose_in_hip(profile, q_legs[li, k][None])[0]
            got = data.oMf[robot.foot_frame_ids[li]].homogeneous
            np.testing.assert_allclose(got, expected, atol=1e-12, err_msg=f"{leg} sample {k}")


def test_foot_frame_ids_name_the_feet(robot):
    """RobotModel.foot_frame_ids point at the right_foot and left_foot frames, in LEGS order."""
    names = [robot.model.frames[i].name for i in robot.foot_frame_ids]
    assert names == ["right_foot", "left_foot"]


def test_fk_is_vectorised_consistently(profile, rng):
    """Batch FK equals one-by-one FK (no cross-talk between samples)."""
    q = random_q(profile, rng, 64)
    batch = foot_pose_in_hip(profile, q)
    single = np.stack([foot_pose_in_hip(profile, q[i:i + 1])[0] for i in range(64)])
    np.testing.assert_array_equal(batch, single)


@pytest.mark.parametrize("leg", LEGS)
def test_hip_origins_symmetric(profile, leg):
    """The two hip origins sit at +/- hip_spacing / 2 on y, on the pelvis x-z plane."""
    side = {"right": -1, "left": 1}[leg]
    np.testing.assert_allclose(profile.hip_origin_in_pelvis(leg), [0, side * profile.hip_spacing_m / 2, 0])
