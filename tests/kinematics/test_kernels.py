"""Each compiled loop in ``kinematics/_kernels.pyx`` equals its numpy form, on random input.

analyze runs the compiled loops; the numpy forms are the readable references (and are tested
against independent computations elsewhere). A kernel that drifts from its reference fails here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaitdeck.gait.analysis import central_differences
from gaitdeck.gait.world import pelvis_and_foot_poses
from gaitdeck.kinematics import _kernels
from gaitdeck.kinematics.actuators import available_torque
from gaitdeck.kinematics.dynamics import sole_box
from gaitdeck.kinematics.leg_fk import foot_pose_in_hip
from gaitdeck.kinematics.leg_ik import reach_deficit, solve_leg_ik_candidates

from .references import contact_split, leg_joint_torques, rnea_inputs_reference, zmp_multimass


def random_pelvis(rng, n, pitch=0.1):
    yaw = rng.uniform(-math.pi, math.pi, n)
    pelvis = np.zeros((n, 4, 4))
    c, s, cp, sp = np.cos(yaw), np.sin(yaw), math.cos(pitch), math.sin(pitch)
    pelvis[:, 0, 0], pelvis[:, 0, 1], pelvis[:, 0, 2] = c * cp, -s, c * sp
    pelvis[:, 1, 0], pelvis[:, 1, 1], pelvis[:, 1, 2] = s * cp, c, s * sp
    pelvis[:, 2, 0], pelvis[:, 2, 2] = -sp, cp
    pelvis[:, :3, 3] = rng.normal(size=(n, 3))
    pelvis[:, 3, 3] = 1.0
    return pelvis, yaw


def test_leg_ik_principal_is_the_first_closed_form_branch(profile, rng):
    q = rng.uniform(profile.joint_min_rad, profile.joint_max_rad, size=(500, 6))
    poses = foot_pose_in_hip(profile, q)
    poses[::7, :3, 3] *= 1.6  # some out of reach: the deficit must say so
    got, deficit = np.empty((500, 6)), np.empty(500)
    _kernels.leg_ik_principal(profile.l3, profile.l4, profile.l6, np.ascontiguousarray(poses), got, deficit)
    np.testing.assert_allclose(deficit, reach_deficit(profile, poses), atol=1e-14)
    cand, _ = solve_leg_ik_candidates(profile, poses)
    ok = deficit <= 0
    np.testing.assert_allclose(got[ok], cand[ok, 0], atol=1e-12)


def test_dh_frames_equal_leg_frames_in_hip(profile, robot, rng):
    from gaitdeck.kinematics.leg_fk import leg_frames_in_hip

    q = rng.uniform(-1.5, 1.5, size=(2, 40, 6))
    np.testing.assert_allclose(robot.leg_frames(q), leg_frames_in_hip(profile, q.reshape(80, 6)).reshape(2, 40, 8, 4, 4),
                               atol=1e-14)


def test_pelvis_and_foot_poses(profile, rng):
    m = 50
    walk = rng.normal(size=(m, 3))
    feet = rng.normal(scale=0.1, size=(2, m, 3))
    yaw = rng.normal(scale=0.3, size=(2, m))
    hip_y = np.array([-profile.hip_spacing_m / 2, profile.hip_spacing_m / 2])
    pelvis, poses = np.empty((m, 4, 4)), np.empty((2, m, 4, 4))
    _kernels.pelvis_and_foot_poses(walk, feet, yaw, 0.6, 0.2, hip_y, pelvis, poses)
    ref_pelvis, ref_poses = pelvis_and_foot_poses(walk, feet, yaw, 0.6, 0.2, hip_y)
    np.testing.assert_allclose(pelvis, ref_pelvis, atol=1e-14)
    np.testing.assert_allclose(poses, ref_poses, atol=1e-14)


def test_leg_torques_equal_leg_joint_torques(profile, robot, rng):
    n, k = 30, 2
    m = n + 2 * k
    pelvis, _ = random_pelvis(rng, m)
    q = rng.uniform(profile.joint_min_rad, profile.joint_max_rad, size=(2, m, 6))
    frames = robot.leg_frames(q)
    tau = rng.normal(size=(n, robot.model.nv))
    force, moment = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    share = rng.uniform(size=(2, n))
    share[0, ::7] = 0.0  # a foot carrying nothing (its centre of pressure NaN)
    cop = rng.normal(scale=0.2, size=(2, n, 2))
    cop[0, ::7] = np.nan
    tau_legs = np.ascontiguousarray(tau[:, robot.leg_v_index_c].transpose(1, 0, 2))
    out = _kernels.leg_torques(pelvis, robot._hip_y, frames, tau_legs, np.concatenate([force, moment], axis=1),
                               share, cop, k)
    assert out.shape == (2, n, 6)
    # the numpy form from joint axes and origins in the world
    inner = slice(k, k + n)
    axes, origins = np.empty((2, n, 6, 3)), np.empty((2, n, 6, 3))
    for leg in range(2):
        hip = np.eye(4)
        hip[1, 3] = robot._hip_y[leg]
        world = pelvis[inner] @ hip
        fr = frames[leg, inner, :6]
        axes[leg] = np.einsum("nij,nkj->nki", world[:, :3, :3], fr[..., :3, 2])
        origins[leg] = np.einsum("nij,nkj->nki", world[:, :3, :3], fr[..., :3, 3]) + world[:, None, :3, 3]
    tau_legs = np.stack([tau[:, robot.leg_v_index[leg]] for leg in range(2)])
    ref = leg_joint_torques(tau_legs, axes, origins, force, moment, share, cop)
    np.testing.assert_allclose(out, ref, atol=1e-12)
    np.testing.assert_array_equal(out[0, ::7], tau_legs[0, ::7])


def test_sole_corners(profile, rng):
    feet = rng.normal(size=(2, 25, 4))
    corners, centers = np.empty((2, 25, 4, 2)), np.empty((2, 25, 2))
    local = profile.sole_corners_in_foot() + np.array([[0.0, -0.015], [0.0, 0.015]])[:, None]  # mirrored offsets
    _kernels.sole_corners(feet, np.ascontiguousarray(local), corners, centers)
    c, s = np.cos(feet[..., 3]), np.sin(feet[..., 3])
    lx, ly = local[:, None, :, 0], local[:, None, :, 1]  # (2, 1, 4): each leg its own sole
    ref = np.stack([feet[..., None, 0] + c[..., None] * lx - s[..., None] * ly,
                    feet[..., None, 1] + s[..., None] * lx + c[..., None] * ly], axis=-1)
    np.testing.assert_allclose(corners, ref, atol=1e-14)
    np.testing.assert_allclose(centers, ref.mean(axis=2), atol=1e-14)


def test_zmp_multimass_kernel(rng):
    n, b, k = 40, 13, 3
    pos = rng.normal(size=(n + 2 * k, b, 3))
    acc = rng.normal(size=(n, b, 3))
    masses = rng.uniform(0.1, 3.0, b)
    out = np.empty((n, 2))
    _kernels.zmp_multimass(pos, acc, masses, 9.81, k, out)
    np.testing.assert_allclose(out, zmp_multimass(pos[k:k + n], acc, masses, 9.81), atol=1e-12)


def test_contact_split_kernel(profile, rng):
    n = 200
    zmp = rng.normal(scale=0.15, size=(n, 2))
    zmp[::11] = np.nan
    feet = np.concatenate([rng.normal(scale=0.12, size=(2, n, 2)), np.zeros((2, n, 1)),
                           rng.normal(scale=0.4, size=(2, n, 1))], axis=2)
    feet[1, ::13] = feet[0, ::13]  # coincident soles: split evenly
    local = np.ascontiguousarray(profile.sole_corners_in_foot() + np.array([[0.0, -0.015], [0.0, 0.015]])[:, None])
    corners, centers = np.empty((2, n, 4, 2)), np.empty((2, n, 2))
    _kernels.sole_corners(feet, local, corners, centers)
    contact = rng.uniform(size=(2, n)) < 0.7
    share, cop = np.empty((2, n)), np.empty((2, n, 2))
    _kernels.contact_split(zmp, feet, sole_box(local), centers, np.ascontiguousarray(contact).view(np.uint8), share,
                           cop)
    ref_share, ref_cop = contact_split(zmp, feet, local, contact)
    # the reference finds a held split's segment by trying directions, refined to ~1e-11 rad;
    # the soles are mirrored 15 mm off their ankles (some segments then turn past the direction
    # opposite the centre line: the kernel's viewing cones are cut at +/- pi)
    np.testing.assert_allclose(share, ref_share, atol=1e-8)
    np.testing.assert_allclose(cop, ref_cop, atol=1e-8)  # NaN in the same places
    same = np.abs(share - ref_share).max(axis=0) < 1e-12
    assert same.mean() > 0.9
    both = contact[0] & contact[1]
    assert both.sum() > 50 and np.any(np.abs(share[0, both] - 0.5) > 0.1)


def test_joint_load_stats(profile, rng):
    n = 70
    dq, tau = rng.normal(scale=2, size=(2, n, 6)), rng.normal(scale=10, size=(2, n, 6))
    avail = available_torque(profile, dq)
    excess = np.maximum(0.0, rng.normal(size=(2, n, 6)) - 2.5)
    where, worst = np.empty(4, dtype=np.int64), np.empty(4)
    _kernels.joint_load_stats(dq, tau, avail, profile.max_joint_speed_rad_s, profile.max_joint_torque_nm, excess,
                              where, worst)
    ratios = [np.abs(dq) / profile.max_joint_speed_rad_s, np.abs(tau) / np.maximum(avail, 1e-9),
              np.abs(tau) / profile.max_joint_torque_nm, excess]
    for i, r in enumerate(ratios):
        assert where[i] == int(np.argmax(r)) and worst[i] == pytest.approx(r.max(), rel=1e-15)


def test_rnea_inputs_equal_the_numpy_reference(robot, rng):
    n, k, dt = 50, 3, 0.004
    m = n + 2 * k
    t = np.arange(m) * dt
    yaw = 0.3 * np.sin(2 * t) + 0.5 * t  # unwrapped, turning
    pelvis, _ = random_pelvis(rng, m, pitch=0.15)
    c, s, cp, sp = np.cos(yaw), np.sin(yaw), math.cos(0.15), math.sin(0.15)
    pelvis[:, 0, 0], pelvis[:, 0, 1], pelvis[:, 0, 2] = c * cp, -s, c * sp
    pelvis[:, 1, 0], pelvis[:, 1, 1], pelvis[:, 1, 2] = s * cp, c, s * sp
    pelvis[:, :3, 3] = np.stack([0.1 * t, 0.02 * np.sin(3 * t), 0.6 + 0 * t], axis=1)
    q = 0.3 * np.sin(np.outer(t, np.arange(1, 7)))[None].repeat(2, axis=0)
    got = _kernels.rnea_inputs(pelvis, yaw, 0.15, np.ascontiguousarray(q), robot.leg_q_index_c, robot.leg_v_index_c, k, dt)
    assert [g.shape for g in got] == [(n, robot.model.nq), (n, robot.model.nv), (n, robot.model.nv), (2, n, 6), (2, n, 6)]
    ref = rnea_inputs_reference(robot, pelvis, yaw, 0.15, q, k, dt)
    for a, b in zip(got, ref):
        np.testing.assert_allclose(a, b, atol=1e-9)
    d1, d2 = central_differences(q, k, dt, axis=1)
    np.testing.assert_allclose(got[3], d1, atol=1e-12)
    np.testing.assert_allclose(got[4], d2, atol=1e-9)


def _point_segment(p, q0, q1):
    t = np.clip((p - q0) @ (q1 - q0) / ((q1 - q0) @ (q1 - q0)), 0.0, 1.0)
    return np.hypot(*(p - q0 - t * (q1 - q0)))


def quad_distance_reference(a: np.ndarray, b: np.ndarray) -> float:
    """Separating-axis test; overlap -> minus the smallest overlap along the edge normals;
    apart -> the smallest corner-to-edge distance."""
    depth = np.inf
    for poly in (a, b):
        for i in range(4):
            e = poly[(i + 1) % 4] - poly[i]
            normal = np.array([-e[1], e[0]]) / np.hypot(*e)
            pa, pb = a @ normal, b @ normal
            overlap = min(pa.max(), pb.max()) - max(pa.min(), pb.min())
            if overlap < 0:  # a separating axis: the soles are apart
                return min(min(_point_segment(p, b[j], b[(j + 1) % 4]) for p in a for j in range(4)),
                           min(_point_segment(p, a[j], a[(j + 1) % 4]) for p in b for j in range(4)))
            depth = min(depth, overlap)
    return -depth


def test_quad_distance(profile, rng):
    local = profile.sole_corners_in_foot()[0]
    n = 300
    poses = np.concatenate([rng.normal(scale=0.15, size=(n, 2)), rng.uniform(-1, 1, (n, 1))], axis=1)
    rot = lambda th: np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])  # noqa: E731
    a = np.stack([local @ rot(p[2] * 0.3).T for p in poses])
    b = np.stack([local @ rot(p[2]).T + p[:2] for p in poses])
    out = np.empty(n)
    _kernels.quad_distance(a, b, out)
    ref = np.array([quad_distance_reference(a[i], b[i]) for i in range(n)])
    np.testing.assert_allclose(out, ref, atol=1e-12)
    assert (out < 0).any() and (out > 0).any()
    # analytic: two level soles side by side overlapping by 4 cm laterally -> -0.04
    a1 = local[None] + [0.0, 0.0]
    b1 = local[None] + [0.0, profile.sole_width_m - 0.04]
    _kernels.quad_distance(np.ascontiguousarray(a1), np.ascontiguousarray(b1), out[:1])
    assert out[0] == pytest.approx(-0.04, abs=1e-12)


def test_feet_stats(profile, rng):
    r_n = 80
    corners = np.empty((2, r_n, 4, 2))
    feet = np.zeros((2, r_n, 4))
    feet[0, :, 1], feet[1, :, 1] = -0.09, 0.09
    feet[1, 30:40, 1] = -0.02  # soles overlap here
    lift = np.zeros((2, r_n))
    lift[0, 10:25] = 0.03 * np.sin(np.linspace(0, math.pi, 15))
    lift[1, 50:70] = 0.02 * np.sin(np.linspace(0, math.pi, 20))
    lift[1, 32:36] = 0.2  # ...but one of them is high above the other part of the time
    contact = lift <= 0
    raw = np.concatenate([lift[:, -1:], lift, lift[:, :1]], axis=1) - 0.004 * contact[:, [0] + list(range(r_n)) + [0]]
    _kernels.sole_corners(feet, profile.sole_corners_in_foot(), corners, np.empty((2, r_n, 2)))
    fi, fv = np.empty(6, dtype=np.int64), np.empty(6)
    _kernels.feet_stats(corners, lift, profile.foot_height_m, np.ascontiguousarray(contact).view(np.uint8), raw, 0.01,
                        fi, fv)
    d = np.empty(r_n)
    _kernels.quad_distance(np.ascontiguousarray(corners[0]), np.ascontiguousarray(corners[1]), d)
    relevant = np.abs(lift[0] - lift[1]) < profile.foot_height_m
    assert fv[0] == d[relevant].min() and fi[0] == np.flatnonzero(d == d[relevant].min())[0]
    collide = np.flatnonzero((d < 0) & relevant)
    assert fi[1] == collide[0] == 30 and fv[1] == d[30]
    peaks = [np.where(~contact[leg], lift[leg], -np.inf).max() for leg in range(2)]
    assert fv[2] == min(peaks) and fi[2] == int(np.argmin(peaks)) and lift[fi[2], fi[3]] == min(peaks)
    vz = np.abs(raw[:, 1:-1] - raw[:, :-2]) / 0.01
    td = contact & ~np.roll(contact, 1, axis=1)
    speeds = np.where(td, vz, 0.0)
    assert fv[4] == pytest.approx(speeds.max()) and (fi[4], fi[5]) == np.unravel_index(np.argmax(speeds), speeds.shape)


def test_pelvis_and_foot_poses_with_a_height_and_pitch_per_sample(profile, rng):
    """The numpy reference takes one hip height and torso pitch per sample (a ramp between
    sets, gait.player): the same as calling it sample by sample with scalars."""
    m = 40
    walk = rng.normal(size=(m, 3)) * 0.1
    feet = rng.normal(size=(2, m, 3)) * 0.1
    yaw = rng.normal(size=(2, m)) * 0.2
    height, pitch = 0.55 + 0.1 * rng.random(m), 0.3 * (rng.random(m) - 0.5)
    hip_y = np.array([-0.08, 0.08])
    pelvis, poses = pelvis_and_foot_poses(walk, feet, yaw, height, pitch, hip_y)
    for k in range(m):
        p1, q1 = pelvis_and_foot_poses(walk[k:k + 1], feet[:, k:k + 1], yaw[:, k:k + 1], float(height[k]),
                                       float(pitch[k]), hip_y)
        np.testing.assert_allclose(pelvis[k], p1[0], atol=1e-15)
        np.testing.assert_allclose(poses[:, k], q1[:, 0], atol=1e-15)
