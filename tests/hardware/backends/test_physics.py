"""The MuJoCo physics backend: the model against the profile and pinocchio, then real physics
runs (stand, walk, an unstable gait, a push with and without the section 4.4 stabiliser).

The gaits are played open loop from the analysed cycle (``analyze(...).joint_angles``,
interpolated in time) after an entry from the stand pose: sway first with the feet flat
(the gait's own lateral motion, amplitude ramped over two cycles), then a cross-fade to the
full gait over two more. A plain joint blend from stand lifts a foot before the sway has
carried the COM over the other foot, which the analysis itself calls unstable, and in MuJoCo
it tips the robot over during the entry.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

from gaitdeck.gait.analysis import analyze
from gaitdeck.gait.params import GaitParams
from gaitdeck.gait.presets import get_preset
from gaitdeck.gait.world import pelvis_and_foot_poses
from gaitdeck.hardware.backends.base import BackendError, JointCommand
from gaitdeck.hardware.backends.mujoco_model import (
    LinkInertial, ModelOptions, build_model, foot_site_name, joint_name, leg_link_inertials, servo_joint_model,
    tilt_rad,
)
from gaitdeck.kinematics.robot_model import link_name
from gaitdeck.hardware.backends.physics import PhysicsBackend, PhysicsOptions
from gaitdeck.hardware.stabiliser import StabiliserGains, stabiliser_offsets
from gaitdeck.kinematics.actuators import joint_current
from gaitdeck.kinematics.leg_fk import foot_pose_in_hip, zero_pose_frames
from gaitdeck.kinematics.leg_ik import solve_legs_ik
from gaitdeck.kinematics.profile import JOINTS, LEGS

GRAVITY = 9.81
#: The stabiliser gains tuned in this model (see test_push_with_and_without_stabiliser).
TUNED_GAINS = StabiliserGains(ankle_roll_s=0.1, ankle_pitch_s=0.05)


# --- playing a gait ------------------------------------------------------------------------
def stand_pose(params: GaitParams, profile) -> np.ndarray:
    """(2, 6) joint angles [rad] with both feet flat on the ground at the gait's rest position
    (x_offset, +/- stance_width / 2) and the hips at hip_height."""
    feet = np.zeros((2, 1, 3))
    feet[:, 0, 0] = params.x_offset
    feet[:, 0, 1] = [-params.stance_width / 2, params.stance_width / 2]
    hip_y = np.array([profile.hip_origin_in_pelvis(leg)[1] for leg in LEGS])
    _, poses = pelvis_and_foot_poses(np.zeros((1, 3)), feet, np.zeros((2, 1)), params.hip_height,
                                     params.torso_pitch, hip_y)
    q, _ = solve_legs_ik(profile, poses, np.zeros(1))
    return q[:, 0]


def sway_only(params: GaitParams) -> GaitParams:
    """The gait's lateral sway with both feet kept on the ground (no x, yaw, lift)."""
    d = params.model_dump()
    d["x"]["terms"], d["yaw"]["terms"] = [], []
    d["z"]["terms"] = [{"amplitude": 0.001, "multiple": 1, "phase": 0.0}]
    d["z_ground_offset"] = -0.01  # the z sum never clears the ground
    return GaitParams.model_validate(d)


def cycle_goal(result, t_s: float) -> np.ndarray:
    """(2, 6) joint angles of an analysed cycle at time t [s], periodic, linear in time."""
    n = result.time_s.size
    s = (t_s / result.dt_s) % n
    i = int(s)
    f = s - i
    return (1.0 - f) * result.joint_angles[:, i] + f * result.joint_angles[:, (i + 1) % n]


def _smoothstep(x: float) -> float:
    x = min(1.0, max(0.0, x))
    return x * x * (3.0 - 2.0 * x)


@dataclass
class Run:
    fallen: bool
    time_s: np.ndarray  # (N,)
    torso_m: np.ndarray  # (N, 3)
    tilt_rad: np.ndarray  # (N,)

    @property
    def end_s(self) -> float:
        return float(self.time_s[-1])

    def speed_m_s(self, after_s: float) -> float:
        """Mean forward speed of the torso after ``after_s`` [m/s]."""
        sel = self.time_s >= after_s
        return float((self.torso_m[sel][-1, 0] - self.torso_m[sel][0, 0]) / (self.time_s[sel][-1] - self.time_s[sel][0]))


def play(params: GaitParams, profile, seconds: float, *, gains: StabiliserGains = StabiliserGains(),
         push: tuple[float, np.ndarray] | None = None, backend: PhysicsBackend | None = None,
         tick_s: float = 0.01, sway_cycles: float = 2, blend_cycles: float = 2) -> Run:
    """Drive the physics robot with a gait's joint goals at ``1 / tick_s`` Hz, stabiliser
    offsets added from the last measured gyro; ``push`` = (time [s], impulse (3,) [N s])."""
    result = analyze(params, profile)
    sway = analyze(sway_only(params), profile)
    period = params.period_s
    stand = stand_pose(params, profile)
    backend = backend or PhysicsBackend(profile)
    meas = backend.open(stand)
    times, torso, tilt = [], [], []
    for k in range(1, int(round(seconds / tick_s)) + 1):
        t = k * tick_s
        w_sway = _smoothstep(t / (sway_cycles * period))
        w_gait = _smoothstep((t - sway_cycles * period) / (blend_cycles * period))
        goal = stand + w_sway * (cycle_goal(sway, t) - stand)
        goal = goal + w_gait * (cycle_goal(result, t) - goal)
        if push is not None and abs(t - push[0]) < tick_s / 2:
            backend.push(push[1])
        meas = backend.step(JointCommand(goal + stabiliser_offsets(meas.gyro_rad_s, gains)), tick_s)
        times.append(meas.time_s)
        torso.append(meas.torso_position_m)
        tilt.append(tilt_rad(meas.torso_quat_wxyz))
        if meas.fallen:
            break
    return Run(meas.fallen, np.array(times), np.array(torso), np.array(tilt))


@pytest.fixture(scope="module")
def model(profile):
    return build_model(profile)


# --- the model ---------------------------------------------------------------------------------
def test_model_mass_is_the_profile_mass(profile, model):
    m, _ = model
    assert abs(m.body_mass.sum() - profile.total_mass_kg) < 1e-6


def test_massless_links_borrow_mass_without_moving_mass_or_inertia(profile):
    options = ModelOptions()
    links = leg_link_inertials(profile, options)
    bodies = {b.joint_index: b for b in profile.leg_bodies}
    for i, link in enumerate(links):
        if i not in bodies:
            assert link.mass_kg == pytest.approx(options.link_mass_kg)
    # Mass, first moment and inertia about the hip origin of the whole leg at zero pose are
    # the profile's (all leg link frames are parallel to frame 0 there).
    def moments(items: list[LinkInertial]):
        mass = sum(x.mass_kg for x in items)
        first = sum(x.mass_kg * x.com_in_frame0 for x in items)
        inertia = sum(x.inertia_kg_m2 + x.mass_kg * (x.com_in_frame0 @ x.com_in_frame0 * np.eye(3)
                                                    - np.outer(x.com_in_frame0, x.com_in_frame0)) for x in items)
        return mass, first, inertia

    profile_links = [LinkInertial(b.mass_kg, b.com_m, b.inertia_kg_m2) for b in profile.leg_bodies]
    for got, want in zip(moments(links), moments(profile_links)):
        np.testing.assert_allclose(got, want, atol=1e-12)


def _set_pose(m, d, q_legs, pelvis_xyz):
    d.qpos[:] = 0.0
    d.qpos[0:3] = pelvis_xyz
    d.qpos[3] = 1.0
    for leg_i, leg in enumerate(LEGS):
        for j, joint in enumerate(JOINTS):
            d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint_name(leg, joint))]] = q_legs[leg_i, j]
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)


def test_com_matches_pinocchio_at_stand_and_random_poses(profile, robot, model, rng):
    import pinocchio as pin

    m, _ = model
    d = mujoco.MjData(m)
    stand = stand_pose(get_preset("forward_walk"), profile)
    samples = [stand] + [rng.uniform(profile.joint_min_rad, profile.joint_max_rad, size=(2, 6)) for _ in range(10)]
    pelvis = np.eye(4)
    pelvis[:3, 3] = [0.1, -0.2, 0.6]
    for q in samples:
        _set_pose(m, d, q, pelvis[:3, 3])
        q_pin = robot.configuration(pelvis[None], q[:, None, :])[0]
        np.testing.assert_allclose(d.subtree_com[0], pin.centerOfMass(robot.model, robot.data, q_pin), atol=1e-9)


def test_foot_pose_and_joint_axes_match_the_leg_fk(profile, model, rng):
    m, _ = model
    d = mujoco.MjData(m)
    zero = zero_pose_frames(profile)
    for leg in LEGS:
        for i, joint in enumerate(JOINTS):
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint_name(leg, joint))
            np.testing.assert_allclose(m.jnt_axis[jid], zero[i, :3, 2], atol=1e-12)  # axes z, x, y, y, y, x
            np.testing.assert_allclose(m.jnt_range[jid], [profile.joint_min_rad[i], profile.joint_max_rad[i]])
    q = rng.uniform(profile.joint_min_rad, profile.joint_max_rad, size=(20, 2, 6))
    pelvis_xyz = np.array([0.3, 0.1, 0.7])
    for sample in q:
        _set_pose(m, d, sample, pelvis_xyz)
        for leg_i, leg in enumerate(LEGS):
            fk = foot_pose_in_hip(profile, sample[leg_i][None])[0]  # Eq. 2.9, in the hip frame 0
            site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, foot_site_name(leg))
            hip = pelvis_xyz + profile.hip_origin_in_pelvis(leg)
            np.testing.assert_allclose(d.site_xpos[site] - hip, fk[:3, 3], atol=1e-12)
            np.testing.assert_allclose(d.site_xmat[site].reshape(3, 3), fk[:3, :3], atol=1e-12)


def test_servo_model_through_the_gears(profile, model):
    m, ix = model
    options = ModelOptions()
    drive = servo_joint_model(profile, options)
    for i, a in enumerate(profile.actuators):
        k_servo = a.servo.stall_torque_nm / (options.compliance_slope_ticks * a.servo.resolution_rad)
        assert drive.kp_nm_per_rad[i] == pytest.approx(a.servos * a.gear_ratio**2 * k_servo)
        # back-EMF damping: zero torque at the no-load speed (the torque-speed line)
        assert drive.damping_nm_s_per_rad[i] * a.max_speed_rad_s == pytest.approx(a.max_torque_nm)
    for leg_i in range(2):
        for j in range(6):
            u = ix.actuator_id[leg_i, j]
            np.testing.assert_allclose(m.actuator_forcerange[u], [-profile.max_joint_torque_nm[j], profile.max_joint_torque_nm[j]])
            assert m.actuator_gainprm[u, 0] == pytest.approx(drive.kp_nm_per_rad[j])
            assert m.dof_damping[ix.dof_adr[leg_i, j]] == pytest.approx(drive.damping_nm_s_per_rad[j])


# --- the backend ---------------------------------------------------------------------------------
def test_life_cycle_and_errors(profile):
    backend = PhysicsBackend(profile)
    assert backend.name == "physics" and backend.simulated_time
    stand = stand_pose(get_preset("forward_walk"), profile)
    with pytest.raises(BackendError):
        backend.step(JointCommand(stand), 0.01)
    with pytest.raises(BackendError):
        backend.open(np.zeros((2, 5)))
    first = backend.open(stand)
    assert first.time_s == 0.0 and not first.fallen
    bad = stand.copy()
    bad[0, 3] = np.nan
    meas = backend.step(JointCommand(bad), 0.01)  # a NaN goal is held, reported, never simulated
    assert [f.code for f in meas.faults] == ["bad_goal"] and np.isfinite(meas.position_rad).all()
    with pytest.raises(BackendError):
        backend.push(np.array([0.0, np.nan, 0.0]))
    info = backend.describe()
    assert info["name"] == "physics" and info["model_mass_kg"] == pytest.approx(profile.total_mass_kg)
    backend.close()
    with pytest.raises(BackendError):
        backend.step(JointCommand(stand), 0.01)
    assert backend.open(stand).time_s == 0.0  # reopens (model kept)


def test_stands_still_for_5_s(profile):
    backend = PhysicsBackend(profile)
    stand = stand_pose(get_preset("forward_walk"), profile)
    first = backend.open(stand)
    tilts, heights = [], []
    for _ in range(500):
        meas = backend.step(JointCommand(stand), 0.01)
        tilts.append(tilt_rad(meas.torso_quat_wxyz))
        heights.append(meas.torso_position_m[2])
    assert not meas.fallen
    assert meas.time_s == pytest.approx(5.0)
    assert max(tilts) < math.radians(1.0)
    assert np.ptp(heights) < 0.005 and abs(heights[-1] - first.torso_position_m[2]) < 0.005
    np.testing.assert_allclose(meas.position_rad, stand, atol=0.02)
    weight = profile.total_mass_kg * GRAVITY
    assert meas.foot_force_n.sum() == pytest.approx(weight, rel=0.03)
    assert meas.foot_force_n.min() > 0.3 * weight  # both feet loaded
    # COP between the feet, inside the soles' x range; IMU reads gravity and no rotation
    params = get_preset("forward_walk")
    cx = params.x_offset + profile.sole_center_offset_m[0]
    assert abs(meas.cop_m[0] - cx) < profile.sole_length_m / 2
    assert abs(meas.cop_m[1]) < params.stance_width / 2
    np.testing.assert_allclose(meas.accel_m_s2, [0, 0, GRAVITY], atol=0.1)
    assert np.abs(meas.gyro_rad_s).max() < 0.01
    np.testing.assert_allclose(np.linalg.norm(meas.torso_quat_wxyz), 1.0)
    n_standby = np.array([a.servos * a.servo.standby_current_a for a in profile.actuators])
    assert (meas.current_a >= n_standby - 1e-12).all() and np.isfinite(meas.current_a).all()


def test_measurements_follow_the_simulation(profile):
    backend = PhysicsBackend(profile)
    stand = stand_pose(get_preset("forward_walk"), profile)
    backend.open(stand)
    for _ in range(8):  # 12.5 ms ticks on a 2 ms step: the remainder is carried, not lost
        meas = backend.step(JointCommand(stand), 0.0125)
    assert meas.time_s == pytest.approx(0.1, abs=backend.model_options.timestep_s)
    m, d, ix = backend.model, backend.data, backend._index
    # current = kinematics.actuators.joint_current of the motor torque (P term + back-EMF)
    tau = d.actuator_force[ix.actuator_id] + d.qfrc_damper[ix.dof_adr]
    np.testing.assert_allclose(meas.current_a, joint_current(profile, tau))
    # COP: the same as from mj_contactForce, and the touch sensors carry the same load
    total, moment = 0.0, np.zeros(2)
    f6 = np.zeros(6)
    for i in range(d.ncon):
        if ix.floor_geom in d.contact.geom[i]:
            mujoco.mj_contactForce(m, d, i, f6)
            total += f6[0]
            moment += f6[0] * d.contact.pos[i, :2]
    np.testing.assert_allclose(meas.cop_m, moment / total, atol=1e-9)
    assert meas.foot_force_n.sum() == pytest.approx(total, rel=1e-6)
    # lifted off the floor: no COP, no foot force
    d.qpos[2] += 0.3
    mujoco.mj_forward(m, d)
    meas = backend.step(JointCommand(stand), backend.model_options.timestep_s)
    assert meas.cop_m is None and np.allclose(meas.foot_force_n, 0.0)


def test_push_is_the_impulse_on_the_torso(profile):
    backend = PhysicsBackend(profile, options=PhysicsOptions(push_duration_s=0.1))
    stand = stand_pose(get_preset("march_in_place"), profile)
    backend.open(stand)
    impulse = np.array([0.0, 2.0, 0.0])
    backend.push(impulse)
    ix = backend._index
    meas = backend.step(JointCommand(stand), 0.01)
    np.testing.assert_allclose(backend.data.xfrc_applied[ix.pelvis_body, :3], impulse / 0.1)  # J spread over 0.1 s
    for _ in range(9):
        meas = backend.step(JointCommand(stand), 0.01)
    assert not backend.data.xfrc_applied.any()  # over after exactly the window
    assert meas.torso_position_m[1] > 0.002 and not meas.fallen  # shoved to +y, stands


@pytest.mark.parametrize("gains", [StabiliserGains(), TUNED_GAINS], ids=["no_stabiliser", "stabiliser"])
def test_forward_walk_walks_10_s_at_the_predicted_speed(profile, gains):
    params = get_preset("forward_walk")
    predicted = analyze(params, profile).summary.forward_speed_m_s
    entry_s = 4 * params.period_s  # 2 cycles of sway + 2 of cross-fade
    run = play(params, profile, entry_s + 10.0, gains=gains)
    assert not run.fallen and run.end_s == pytest.approx(entry_s + 10.0)
    measured = run.speed_m_s(after_s=entry_s)
    ratio = measured / predicted
    print(f"forward_walk {gains}: {run.torso_m[-1, 0] - run.torso_m[0, 0]:.3f} m in {run.end_s:.1f} s, "
          f"{measured:.4f} m/s over the last 10 s vs {predicted:.4f} predicted (ratio {ratio:.3f}), "
          f"max tilt {math.degrees(run.tilt_rad.max()):.1f} deg")
    assert 0.85 < ratio < 1.15  # open loop on compliant servos: within 15 % of the plan
    assert run.tilt_rad.max() < math.radians(10)
    assert abs(run.torso_m[-1, 1] - run.torso_m[0, 1]) < 0.2  # no sideways drift


def test_a_gait_the_analysis_calls_unstable_falls(profile):
    d = get_preset("forward_walk").model_dump()
    d["y"]["terms"] = []  # no sway: the COM never goes over the stance foot
    params = GaitParams.model_validate(d)
    assert analyze(params, profile).summary.stable is False
    backend = PhysicsBackend(profile)
    run = play(params, profile, 15.0, backend=backend)
    assert run.fallen
    print(f"forward_walk without sway: fallen at {run.end_s:.2f} s")
    stand = stand_pose(params, profile)
    assert backend.step(JointCommand(stand), 0.01).fallen  # latched


def test_push_with_and_without_stabiliser(profile):
    """Fig. 7.15: the same lateral shove during march_in_place, without and with the IMU
    feedback, at 8 instants spread over one cycle (the outcome depends on the stepping phase)."""
    params = get_preset("march_in_place")
    impulse = np.array([0.0, 4.0, 0.0])  # 4 N s: 0.33 m/s of sideways COM velocity on 12.1 kg
    outcomes = {}
    for name, gains in (("zero", StabiliserGains()), ("tuned", TUNED_GAINS)):
        falls, tilts = 0, []
        for k in range(8):
            t_push = round(7.5 + k * params.period_s / 8, 2)
            run = play(params, profile, t_push + 5.0, gains=gains, push=(t_push, impulse))
            falls += run.fallen
            tilts.append(math.degrees(run.tilt_rad[run.time_s >= t_push].max()))
        outcomes[name] = (falls, tilts)
        print(f"push {impulse[1]:g} N s, gains {gains}: {falls}/8 fell, max tilt per phase {np.round(tilts, 1).tolist()} deg")
    (falls0, tilts0), (falls1, tilts1) = outcomes["zero"], outcomes["tuned"]
    assert falls1 < falls0
    assert np.median(tilts1) < np.median(tilts0)


def test_runs_well_over_10x_real_time_at_100_hz(profile):
    params = get_preset("forward_walk")
    result = analyze(params, profile)
    backend = PhysicsBackend(profile)
    backend.open(stand_pose(params, profile))
    goals = [cycle_goal(result, k * 0.01) for k in range(1, 1001)]
    wall, cpu = time.perf_counter(), time.process_time()
    for goal in goals:
        backend.step(JointCommand(goal), 0.01)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    print(f"10 s of simulation at 100 Hz: {wall:.2f} s wall ({10 / wall:.0f}x real time), {cpu:.2f} s CPU ({10 / cpu:.0f}x)")
    assert 10.0 / cpu > 10.0  # CPU time: the other users of this machine do not count


@pytest.mark.parametrize("name, value", [("gyro_noise_rad_s", -0.1), ("settle_s", -1.0), ("push_duration_s", 0.0),
                                         ("fall_tilt_rad", 0.0), ("fall_height_fraction", 1.0),
                                         ("airborne_force_n", -1.0)])
def test_a_physics_option_out_of_range_is_refused_by_name(name, value):
    with pytest.raises(BackendError, match=rf"^{name}: {value!r} is out of range"):
        PhysicsOptions(**{name: value})


def test_the_mujoco_robot_mirrors_the_left_legs_bodies(profile_dict):
    """Off-plane COMs and products of inertia reach MuJoCo as pinocchio has them: equal COM
    and equal shin inertias (3x3, the body axes being the world's at the stand pose)."""
    import pinocchio as pin

    from gaitdeck.kinematics.profile import profile_from_dict
    from gaitdeck.kinematics.robot_model import RobotModel

    profile_dict["bodies"]["thigh"]["com"]["value"] = [0.01, -0.015, -0.12]
    profile_dict["bodies"]["foot"]["inertia"]["value"] = [0.0012, 0.0031, 0.0030, 0.0002, -0.0003, 0.0001]
    profile_dict["bodies"]["shin"]["inertia"]["value"] = [0.011, 0.0111, 0.0003, 0.0001, -0.0002, 0.0003]
    prof = profile_from_dict(profile_dict)
    model, _ = build_model(prof)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    robot = RobotModel(prof)
    pm = robot.model
    pelvis = np.eye(4)
    pelvis[:3, 3] = data.xpos[model.body("pelvis").id]
    ref = pin.centerOfMass(pm, pm.createData(), robot.configuration(pelvis[None], np.zeros((2, 1, 6)))[0])
    np.testing.assert_allclose(data.subtree_com[0], ref, atol=1e-9)
    for leg in LEGS:  # the shin: no massless neighbour takes a share of it in MuJoCo
        b = model.body(link_name(leg, 3))
        np.testing.assert_allclose(data.xmat[b.id].reshape(3, 3), np.eye(3), atol=1e-12)  # straight legs
        principal = np.zeros(9)
        mujoco.mju_quat2Mat(principal, model.body_iquat[b.id])  # principal axes in the body's
        principal = principal.reshape(3, 3)
        world = principal @ np.diag(model.body_inertia[b.id]) @ principal.T
        pin_i = pm.inertias[pm.getJointId(f"{leg}_knee")]
        np.testing.assert_allclose(world, pin_i.inertia, atol=1e-12)
