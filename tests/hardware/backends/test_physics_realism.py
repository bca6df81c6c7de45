"""The physics robot against over-optimism: in simulation, not from the model's numbers, each
drive gives no more than the real EX-106+ drive (its stall torque, its torque-speed line, its
compliance) and a foot does not hold a load that friction cannot.

The leg tests weld the pelvis to the world (its free joint removed) with the leg in the air and
gravity off, so one joint's drive is all that acts on it; the friction test stands the whole
robot on a floor tilted under it (gravity turned).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from gaitdeck.gait.analysis import analyze
from gaitdeck.gait.player import stand_params
from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware.backends.base import JointCommand
from gaitdeck.hardware.backends.mujoco_model import ModelOptions, build_spec, model_index, servo_joint_model
from gaitdeck.hardware.backends.physics import PhysicsBackend
from gaitdeck.kinematics.profile import JOINTS, default_profile
from gaitdeck.kinematics.robot_model import PELVIS

KNEE, HIP_ROLL, ANKLE_ROLL = (JOINTS.index(j) for j in ("knee", "hip_roll", "ankle_roll"))


@pytest.fixture(scope="module")
def profile():
    return default_profile()


@pytest.fixture(scope="module")
def held(profile):
    """The model with its pelvis welded 0.5 m up, gravity off: (model, index, drive)."""
    options = ModelOptions()
    spec = build_spec(profile, options)
    pelvis = spec.body(PELVIS)
    spec.delete(pelvis.joints[0])
    pelvis.pos = [pelvis.pos[0], pelvis.pos[1], pelvis.pos[2] + 0.5]
    m = spec.compile()
    m.opt.gravity = [0.0, 0.0, 0.0]
    return m, model_index(m), servo_joint_model(profile, options)


def _run(m, ix, goal: np.ndarray, seconds: float, start: np.ndarray, applied: dict | None = None):
    """Step the held leg from ``start`` (2, 6) toward ``goal`` (2, 6) [rad]; ``applied``: {(leg,
    joint): external torque [N m]}. Returns (times, q (T, 2, 6), dq, actuator force (T, 2, 6))."""
    d = mujoco.MjData(m)
    for leg in range(2):
        for j in range(6):
            d.qpos[ix.qpos_adr[leg, j]] = start[leg, j]
            d.ctrl[ix.actuator_id[leg, j]] = goal[leg, j]
    for (leg, j), tau in (applied or {}).items():
        d.qfrc_applied[ix.dof_adr[leg, j]] = tau
    mujoco.mj_forward(m, d)
    out = []
    for _ in range(int(round(seconds / m.opt.timestep))):
        mujoco.mj_step(m, d)
        out.append((d.time, d.qpos[ix.qpos_adr].copy(), d.qvel[ix.dof_adr].copy(),
                    d.actuator_force[ix.actuator_id].copy()))
    t, q, dq, f = (np.array(x) for x in zip(*out))
    return t, q, dq, f


@pytest.mark.parametrize("joint", [KNEE, ANKLE_ROLL])
def test_no_drive_turns_faster_than_the_servo_s_no_load_speed(profile, held, joint):
    """Full command (a goal far away) and no load: the joint reaches the torque-speed line's
    speed, w0 (1 - friction / stall), below the datasheet's no-load speed w0. (The knee's start
    overshoots it by 1.3 % for a few ms: the neighbouring joints' servos give a little under
    its reaction and hand that energy back; never more than 2 %.)"""
    m, ix, drive = held
    a = profile.actuators[joint]
    lo, hi = profile.joint_min_rad[joint], profile.joint_max_rad[joint]
    start = np.zeros((2, 6))
    start[0, joint] = lo + 0.05 * (hi - lo)
    goal = start.copy()
    goal[0, joint] = hi - 0.05 * (hi - lo)
    t, q, dq, force = _run(m, ix, goal, 0.25, start)
    moving = (q[:, 0, joint] - start[0, joint] > 0.2 * (goal[0, joint] - start[0, joint])) & \
             (goal[0, joint] - q[:, 0, joint] > 0.3)
    assert moving.sum() > 10
    expected = a.max_speed_rad_s * (1 - drive.friction_nm[joint] / drive.force_limit_nm[joint])
    assert np.median(dq[moving, 0, joint]) == pytest.approx(expected, rel=0.02)
    assert np.median(dq[moving, 0, joint]) < a.max_speed_rad_s
    assert dq[:, 0, joint].max() <= 1.02 * a.max_speed_rad_s
    np.testing.assert_allclose(force[moving, 0, joint], drive.force_limit_nm[joint], rtol=1e-9)


@pytest.mark.parametrize("joint", [KNEE, HIP_ROLL, ANKLE_ROLL])
def test_a_load_within_the_stall_torque_deflects_the_joint_by_its_compliance(profile, held, joint):
    """Half the stall torque against a joint holding its goal: it gives way by tau / k_p (the
    EX-106+'s compliance slope through the gears), within its gear friction's band."""
    m, ix, drive = held
    start = np.zeros((2, 6))
    start[0, joint] = 0.5 * (profile.joint_min_rad[joint] + profile.joint_max_rad[joint])
    tau = 0.5 * drive.force_limit_nm[joint]
    t, q, dq, force = _run(m, ix, start, 0.5, start, {(0, joint): tau})
    deflection = q[-1, 0, joint] - start[0, joint]
    kp, band = drive.kp_nm_per_rad[joint], drive.friction_nm[joint] / drive.kp_nm_per_rad[joint]
    assert abs(deflection - tau / kp) <= band + 1e-5, (deflection, tau / kp, band)
    assert abs(dq[-1, 0, joint]) < 1e-3


@pytest.mark.parametrize("joint", [KNEE, ANKLE_ROLL])
def test_a_load_beyond_the_stall_torque_overpowers_the_joint(profile, held, joint):
    """1.3 x the stall torque: the drive gives its stall torque and no more, and the joint is
    driven back at the speed its back-EMF line allows: (1.3 tau_s - tau_s - friction) / b."""
    m, ix, drive = held
    start = np.zeros((2, 6))
    lo, hi = profile.joint_min_rad[joint], profile.joint_max_rad[joint]
    start[0, joint] = hi - 0.1 * (hi - lo)
    stall = drive.force_limit_nm[joint]
    t, q, dq, force = _run(m, ix, start, 0.3, start, {(0, joint): -1.3 * stall})
    late = t > 0.1
    assert (q[late, 0, joint] > lo + 0.02).all()  # still moving freely, off the limit
    np.testing.assert_allclose(force[late, 0, joint], stall, rtol=1e-9)  # the drive's most
    expected = -(0.3 * stall - drive.friction_nm[joint]) / drive.damping_nm_s_per_rad[joint]
    assert np.median(dq[late, 0, joint]) == pytest.approx(expected, rel=0.03)


def _stand_on_tilted_floor(profile, friction: float, tilt_deg: float, seconds: float = 2.0) -> float:
    """The robot standing (the engine's stand pose of march_in_place) on a floor of ``friction``
    tilted sideways by ``tilt_deg``: how far its feet slid down the slope in ``seconds`` [m]."""
    stand = analyze(stand_params(get_preset("march_in_place")), profile).joint_angles[:, 0]
    backend = PhysicsBackend(profile, ModelOptions(floor_friction=friction))
    backend.open(stand)
    m, d, ix = backend.model, backend.data, backend._index
    before = d.site_xpos[ix.foot_sites].copy()
    g = 9.81
    m.opt.gravity = [0.0, -g * math.sin(math.radians(tilt_deg)), -g * math.cos(math.radians(tilt_deg))]
    for _ in range(int(round(seconds / 0.01))):
        meas = backend.step(JointCommand(stand), 0.01)
    assert not meas.fallen
    slid = float(-(d.site_xpos[ix.foot_sites][:, 1] - before[:, 1]).mean())
    backend.close()
    return slid


def test_a_foot_slides_once_the_slope_asks_more_than_friction_can_hold(profile):
    """Friction 0.1 (a polished floor): on a 3 degree slope (tan 0.052) the feet hold; on 9
    degrees (tan 0.158) they slide away down it, as the real soles would. (MuJoCo's pyramidal
    cone holds mu along each floor axis and only mu / sqrt 2 on the diagonals: never more.)"""
    assert abs(_stand_on_tilted_floor(profile, 0.1, 3.0)) < 2e-3
    assert _stand_on_tilted_floor(profile, 0.1, 9.0) > 0.05
