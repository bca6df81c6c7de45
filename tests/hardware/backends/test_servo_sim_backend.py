"""The servo-sim backend: the emulated chain built from the servo map, driven by the Dynamixel
backend over its pty with the official SDK, with the analysis's torques as servo loads."""

import json
import math

import numpy as np
import pytest

from gaitdeck.hardware.backends.base import BackendError, JointCommand
from gaitdeck.hardware.bench.bus import STAND_RAD, bench_step, p2_profile
from gaitdeck.hardware.backends.dynamixel import DynamixelBackend
from gaitdeck.hardware.backends.servo_sim import ServoSimBackend
from gaitdeck.hardware.dynamixel.models import EX_106_PLUS
from gaitdeck.hardware.dynamixel.emulator import Fault
from gaitdeck.kinematics.profile import JOINTS, default_profile, profile_from_dict

P1 = default_profile()
KNEE, HIP_ROLL = JOINTS.index("knee"), JOINTS.index("hip_roll")


@pytest.fixture
def sim(request):
    made = []

    def make(*args, **kwargs):
        kwargs.setdefault("manual_clock", True)
        kwargs.setdefault("step_time_limit_s", None)
        b = ServoSimBackend(*args, **kwargs)
        made.append(b)
        return b

    yield make
    for b in made:
        b.close()


def test_the_chain_is_the_servo_map(sim):
    b = sim()
    m = b.open(STAND_RAD)
    assert isinstance(b.bus, DynamixelBackend)  # composition: the real bus code on the pty
    assert sorted(b.chain.ids) == sorted(P1.servo_map.ids)
    states = b.chain.states()
    assert {s.model for s in states.values()} == {"EX-106+"}
    assert all(s.voltage_v == P1.supply_voltage_v for s in states.values())  # the analysis's supply
    assert b.chain.protocol == 1 and b.chain.baud_rate == 1_000_000
    np.testing.assert_allclose(m.position_rad, STAND_RAD, atol=1e-3)
    d = json.loads(json.dumps(b.describe()))
    assert d["name"] == "servo-sim" and d["device"] == b.chain.device_path and d["chain_running"]
    assert b.simulated_time  # manual clock
    chain = b.chain
    b.close()
    assert b.chain is None and not chain.running


def test_goals_reach_the_emulated_servos_on_the_wall_clock(sim):
    b = sim(manual_clock=False, step_time_limit_s=4e-3)
    b.open(STAND_RAD)
    assert not b.simulated_time
    goal = STAND_RAD.copy()
    goal[:, KNEE] += 0.05
    goal[:, HIP_ROLL] -= 0.02
    for _ in range(5):
        b.step(JointCommand(goal), 0.01)
    b.chain.sync()
    expected = b.bus.goal_ticks(goal)
    assert {i: s.goal_position_ticks for i, s in b.chain.states().items()} == expected


def test_open_from_power_up_moves_to_stand_at_the_stand_speed(sim):
    b = sim(start_at_stand=False)
    b.open(STAND_RAD)
    for s in b.chain.states().values():
        assert abs(s.position_ticks - s.goal_position_ticks) <= math.radians(2) * EX_106_PLUS.ticks_per_rad
    assert b.time_s > 0.3  # simulated seconds at 10 rpm


def test_measured_position_follows_goals_at_the_speed_limit(sim):
    b = sim()
    b.open(STAND_RAD)
    goal = STAND_RAD.copy()
    goal[1, KNEE] += 0.2
    track = []
    for _ in range(20):
        m = b.step(JointCommand(goal), 0.01)
        if np.isfinite(m.position_rad[1, KNEE]):
            track.append((b.time_s, m.position_rad[1, KNEE]))
    speed = P1.actuators[KNEE].max_speed_rad_s
    (t1, q1), (t2, q2) = track[0], track[1]
    assert (q2 - q1) / (t2 - t1) == pytest.approx(speed, rel=0.02)
    assert track[-1][1] == pytest.approx(goal[1, KNEE], abs=1e-3)


def test_current_follows_the_forwarded_torque(sim):
    b = sim(load_every=2)
    b.open(STAND_RAD)
    torque = np.array([[0.5, -6.0, 9.0, 15.0, -4.0, 1.5], [-0.5, 6.0, -9.0, 12.0, 4.0, -1.5]])
    last = np.full((2, 6), np.nan)
    for _ in range(8):  # two read rounds
        m = b.step(JointCommand(STAND_RAD, torque), 0.01)
        last = np.where(np.isfinite(m.current_a), m.current_a, last)
    kt = EX_106_PLUS.torque_constant_nm_per_a
    gear = np.array([a.gear_ratio for a in P1.actuators])
    expected = torque / (gear * kt)  # the joint's servos together carry torque / gear
    np.testing.assert_allclose(last, expected, atol=0.011 * 2)  # 10 mA per servo reading
    # each servo carries its share, in its own sense
    assert b.chain.state(6).load_nm == pytest.approx(15.0 / 6) and b.chain.state(7).load_nm == pytest.approx(-15.0 / 6)
    sent = b.load_updates
    for _ in range(6):  # the same torques again: nothing more to send
        b.step(JointCommand(STAND_RAD, torque), 0.01)
    assert b.load_updates == sent


def test_injected_faults_and_a_vanished_chain_are_reported(sim):
    b = sim(reply_timeout_ms=10.0, retry_interval_s=0.05)
    b.open(STAND_RAD)
    b.chain.inject(12, Fault.DISAPPEAR)
    faults = [f for _ in range(40) for f in b.step(JointCommand(STAND_RAD), 0.01).faults]
    assert faults and {(f.code, f.servo_id, f.joint) for f in faults} == {("no_reply", 12, "left.hip_roll")}
    b.chain.stop()  # the emulator goes away under the bus
    m = b.step(JointCommand(STAND_RAD, np.ones((2, 6))), 0.01)
    assert [f.code for f in m.faults] == ["device_lost", "no_reply"]  # first; the servo's fault stays known


def test_protocol_2_chain(sim):
    b = sim(p2_profile())
    m = b.open(STAND_RAD)
    assert b.chain.protocol == 2 and {s.model for s in b.chain.states().values()} == {"MX-106(2.0)"}
    assert np.isfinite(m.position_rad).all() and m.faults == []
    goal = STAND_RAD.copy()
    goal[0, KNEE] += 0.1
    for _ in range(30):
        m = b.step(JointCommand(goal, np.full((2, 6), 2.0)), 0.01)
        assert m.faults == []
    b.chain.sync()
    assert b.chain.state(6).goal_position_ticks == b.bus.goal_ticks(goal)[6]


def test_a_profile_without_servo_map_is_refused(profile_dict):
    del profile_dict["servo_map"]
    with pytest.raises(BackendError, match="no servo_map"):
        ServoSimBackend(profile_from_dict(profile_dict))


def test_step_time_benchmark_runs(capsys):
    """A short run of the benchmark (the numbers are in the report, see hardware/bench/bus.py)."""
    r = bench_step(1, ticks=60, rate_hz=100.0)
    assert r["ticks"] == 60 and 0 < r["step_median_ms"] <= r["step_p99_ms"] <= r["step_max_ms"]
    assert r["reads_per_tick"] >= 1
    with capsys.disabled():
        print(f"\nservo-sim step(), protocol 1, 60 ticks: median {r['step_median_ms']:.2f} ms, "
              f"p99 {r['step_p99_ms']:.2f} ms, {r['reads_per_tick']:.1f} reads per tick")


def test_an_imported_robot_with_its_servo_map_runs_on_the_emulated_bus(sim, rng):
    """``profile import --servo MX-106(2.0)``: the assumed servo map puts each servo's angle at
    its URDF joint's, and the emulated chain built from it holds the robot where it is told."""
    from gaitdeck.hardware.dynamixel.models import MX_106_2, profile_entry
    from gaitdeck.kinematics.urdf_import import ServoChoice, import_urdf

    from ...kinematics.urdf_robots import Variant, humanoid_urdf

    result = import_urdf(humanoid_urdf(Variant(seed=1, rotated_frames=True, reversed_axes=True, knee_bent_rad=0.3)),
                         "t.urdf", servo=ServoChoice("MX-106(2.0)", profile_entry(MX_106_2), 2))
    prof = profile_from_dict(result.document)
    theta = rng.uniform(prof.joint_min_rad, prof.joint_max_rad, size=(6,))
    for s in prof.servo_map.servos:
        leg = result.maps[s.leg]
        assert s.servo_rad(theta[s.joint_index]) == pytest.approx(leg.urdf_angles(theta)[s.joint_index], abs=1e-7)
    stand = np.tile([0.0, 0.0, -0.3, 0.6, -0.3, 0.0], (2, 1))
    b = sim(prof)
    m = b.open(stand)
    assert sorted(b.chain.ids) == list(range(1, 7)) + list(range(11, 17)) and b.chain.protocol == 2
    assert {s.model for s in b.chain.states().values()} == {"MX-106(2.0)"}
    np.testing.assert_allclose(m.position_rad, stand, atol=2e-3)
