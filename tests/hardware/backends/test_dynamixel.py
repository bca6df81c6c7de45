"""The Dynamixel bus backend, with the official dynamixel-sdk, against the emulated chain on a pty.

Each test builds its own chain from the profile's servo map (a chain starts in ~0.2 s) on the
chain's manual clock, which the backend's clock and sleep follow: motion is exact and a test
never waits for the wall clock. The fault tests shorten the reply timeout so that missing replies
cost little. On a loaded host a reply now and then comes past its timeout: assertions
allow for a lost read where it is not their subject.
(That the SDK pings, reads, writes and sync-writes the chain correctly in Protocol 1.0 and 2.0
is tested in ``tests/hardware/dynamixel/test_emulator.py``.)
"""

import json
import math

import numpy as np
import pytest

from gaitdeck.hardware.backends.base import BackendError, JointCommand
from gaitdeck.hardware.bench.bus import STAND_RAD, p2_profile
from gaitdeck.hardware.backends.bus_options import BusOptions
from gaitdeck.hardware.backends.dynamixel import DynamixelBackend
from gaitdeck.hardware.dynamixel.instructions import parse_read, parse_sync_write
from gaitdeck.hardware.dynamixel.packets import HardwareErrorBit, Instruction, P1ErrorBit, P2_ALERT, Protocol
from gaitdeck.hardware.dynamixel.models import EX_106_PLUS, MX_106_2, get_model
from gaitdeck.hardware.dynamixel.emulator import Fault, ServoChain, ServoSpec
from gaitdeck.kinematics.profile import JOINTS, LEGS, default_profile, profile_from_dict

P1 = default_profile()
RIGHT_KNEE = (6, 7)  # the servo map's pair on the right knee (assumed IDs)
KNEE = JOINTS.index("knee")


class Rig:
    """An emulated chain on a manual clock with a DynamixelBackend driving it."""

    def __init__(self, profile=P1, *, at_stand=True, missing=(), models=None, return_delay_us=0, **options):
        smap = profile.servo_map
        specs = []
        for s in smap.servos:
            if s.id in missing:
                continue
            model = get_model((models or {}).get(s.id, s.model))
            ticks = model.rad_to_ticks(s.servo_rad(STAND_RAD[s.leg_index, s.joint_index])) if at_stand else None
            specs.append(ServoSpec(s.id, model.name, ticks))
        self.chain = ServoChain(specs, protocol=smap.protocol, manual_clock=True, return_delay_us=return_delay_us,
                                voltage_v=profile.supply_voltage_v).start()
        self.t = 0.0
        options.setdefault("reply_timeout_ms", 34.0)  # the SDK's; the fault tests shorten it
        options.setdefault("step_time_limit_s", None)  # reads by the wire-time budget only: repeatable
        self.backend = DynamixelBackend(profile, self.chain.device_path, BusOptions(**options),
                                        clock=lambda: self.t, sleep=self.advance)

    def advance(self, dt_s):
        self.chain.advance(dt_s)
        self.t += dt_s

    def step(self, goal=STAND_RAD, dt_s=0.01):
        self.advance(dt_s)
        return self.backend.step(JointCommand(np.array(goal, dtype=float)), dt_s)

    def steps(self, n, goal=STAND_RAD):
        return [self.step(goal) for _ in range(n)]

    def close(self):
        self.backend.close()
        self.chain.stop()


@pytest.fixture
def rig(request):
    made = []

    def make(*args, **kwargs):
        r = Rig(*args, **kwargs)
        made.append(r)
        return r

    yield make
    for r in made:
        r.close()


def codes(measurement):
    return {(f.code, f.servo_id) for f in measurement.faults}


# ---------------------------------------------------------------------------------------------
# joint <-> servo


def test_ticks_rad_round_trip_with_direction_offset_and_gear(rig):
    r = rig()
    b = r.backend
    rng = np.random.default_rng(4)
    lo, hi = P1.joint_min_rad, P1.joint_max_rad
    for _ in range(20):
        q = rng.uniform(lo, hi, size=(2, 6))
        ticks = b.goal_ticks(q)
        for s in P1.servo_map.servos:
            back = b.joint_rad(s.id, ticks[s.id])
            # one tick at the servo is 1/gear of a tick at the joint
            assert abs(back - q[s.leg_index, s.joint_index]) <= 0.5 / EX_106_PLUS.ticks_per_rad / s.gear_ratio + 1e-12
    # at joint zero a servo sits at its offset from the centre tick
    zero = b.goal_ticks(np.zeros((2, 6)))
    assert zero[6] == round(2048 + math.radians(-123) * EX_106_PLUS.ticks_per_rad)
    assert zero[7] == round(2048 + math.radians(123) * EX_106_PLUS.ticks_per_rad)
    # the two servos of a pair turn opposite ways, three servo ticks per joint tick
    q = STAND_RAD.copy()
    before = b.goal_ticks(q)
    q[0, KNEE] += 0.1
    after = b.goal_ticks(q)
    step = 0.3 * EX_106_PLUS.ticks_per_rad
    assert after[6] - before[6] == pytest.approx(step, abs=1) and after[7] - before[7] == pytest.approx(-step, abs=1)
    # the left knee (mirrored) is untouched
    assert after[16] == before[16]


# ---------------------------------------------------------------------------------------------
# open / close


def test_open_sets_up_the_bus_and_holds_the_stand_pose(rig):
    r = rig(return_delay_us=500)  # the factory 500 us
    m = r.backend.open(STAND_RAD)
    states = r.chain.states()
    assert sorted(states) == sorted(P1.servo_map.ids)
    goals = r.backend.goal_ticks(STAND_RAD)
    for dxl_id, st in states.items():
        assert st.torque_enabled and st.goal_position_ticks == goals[dxl_id]
        assert r.chain.read_register(dxl_id, "return_delay_time") == 0
        assert r.chain.read_register(dxl_id, "moving_speed") == 0  # walking: the servo's maximum
    np.testing.assert_allclose(m.position_rad, STAND_RAD, atol=0.5 / EX_106_PLUS.ticks_per_rad)
    np.testing.assert_allclose(m.current_a, 0.0)
    assert m.faults == []
    assert json.loads(json.dumps(r.backend.describe()))["open"]


def test_open_moves_to_stand_slowly_then_sets_the_walking_speed(rig):
    r = rig(at_stand=False)  # powered up at the centre ticks, far from the stand pose
    r.backend.open(STAND_RAD)
    stand_raw = EX_106_PLUS.rad_s_to_speed_raw(P1.servo_map.stand_speed_rad_s)
    speed_writes = [p.packet for p in r.chain.packet_log()
                    if p.packet and p.packet.instruction == Instruction.WRITE and p.packet.params[0] == 32]
    values = {}
    for p in speed_writes:  # a write whose reply came late on a loaded host is sent again: same value
        values.setdefault(p.id, []).append(int.from_bytes(p.params[1:3], "little"))
    assert sorted(values) == sorted(P1.servo_map.ids)
    assert all(set(v[:-1]) == {stand_raw} and v[-1] == 0 for v in values.values())
    last_stand = max(k for k, p in enumerate(speed_writes) if p.params[1:3] != b"\0\0")
    first_walk = min(k for k, p in enumerate(speed_writes) if p.params[1:3] == b"\0\0")
    assert last_stand < first_walk  # the walking speed only once every servo is at the stand pose
    # the slowest servo's travel at the stand speed took the simulated time
    far = max(abs(r.backend.goal_ticks(STAND_RAD)[i] - 2048) for i in P1.servo_map.ids) / EX_106_PLUS.ticks_per_rad
    assert r.t == pytest.approx(far / P1.servo_map.stand_speed_rad_s, abs=0.05)
    for dxl_id, st in r.chain.states().items():
        assert abs(st.position_ticks - st.goal_position_ticks) <= math.radians(2) * EX_106_PLUS.ticks_per_rad


def test_open_names_missing_servos(rig):
    r = rig(missing=(7, 16))
    with pytest.raises(BackendError, match=r"IDs \[7, 16\] \(right\.knee, left\.knee\)"):
        r.backend.open(STAND_RAD)
    assert r.chain.states()[6].torque_enabled is False  # nothing was set up


def test_open_refuses_a_servo_of_another_model(rig):
    r = rig(models={5: "RX-64"})
    with pytest.raises(BackendError, match="5 .*right.hip_pitch.* model number 64"):
        r.backend.open(STAND_RAD)


def test_close_keeps_torque_unless_released(rig):
    r = rig()
    r.backend.open(STAND_RAD)
    r.steps(3)
    r.backend.close()
    assert all(st.torque_enabled for st in r.chain.states().values())
    r.backend.open(STAND_RAD)
    r.backend.close(release=True)
    r.chain.sync()  # torque off is a broadcast sync write: no reply tells when the servos have it
    assert not any(st.torque_enabled for st in r.chain.states().values())


def test_open_writes_the_profile_registers_and_reads_them_back(rig):
    r = rig()
    r.chain.write_register(4, "cw_compliance_slope", 64)  # left from an earlier session (RAM, no power cycle)
    r.backend.open(STAND_RAD)
    wanted = P1.servo_map.registers
    assert wanted["cw_compliance_slope"] == wanted["ccw_compliance_slope"] == 16  # docs/physics.md
    for dxl_id in P1.servo_map.ids:
        for name, value in wanted.items():
            assert r.chain.read_register(dxl_id, name) == value, (dxl_id, name)
    # the EEPROM item was already right: not written again (a write wears the EEPROM)
    eeprom_writes = [p.packet for p in r.chain.packet_log()
                     if p.packet and p.packet.instruction == Instruction.WRITE and p.packet.params[0] == 5]
    assert eeprom_writes == []


def test_a_register_that_does_not_stick_refuses_the_start_naming_servo_and_item(rig, profile_dict):
    # Lock (47) stays 1 until power-off, a write of 0 included: the write succeeds, the value does not stick
    profile_dict["servo_map"]["registers"]["lock"] = {"value": 0, "source": "test"}
    r = rig(profile_from_dict(profile_dict))
    r.chain.write_register(12, "lock", 1)
    with pytest.raises(BackendError, match=r"servo 12 \(left.hip_roll\): lock \(47\) reads 1 after writing 0 "
                                           r"\(servo_map.registers.lock\).*refusing to start"):
        r.backend.open(STAND_RAD)
    # a write the servo refuses: Lock set, an EEPROM value that differs
    r2 = rig()
    r2.chain.write_register(9, "return_delay_time", 250)
    r2.chain.write_register(9, "lock", 1)
    with pytest.raises(BackendError, match=r"servo 9 \(right.ankle_roll\): writing servo_map.registers."
                                           r"return_delay_time \(return_delay_time = 0\) failed: RANGE"):
        r2.backend.open(STAND_RAD)


@pytest.mark.parametrize("name, value, why", [("cw_compliance_slop", 16, "has no such control-table item"),
                                              ("cw_compliance_slope", 255, "allowed 0..254"),
                                              ("present_position", 0, "read-only")])
def test_registers_the_servos_cannot_take_are_refused_before_any_bus_traffic(profile_dict, name, value, why):
    profile_dict["servo_map"]["registers"][name] = {"value": value, "source": "test"}
    with pytest.raises(BackendError, match=rf"servo 1 \(right.hip_yaw\): servo_map.registers.{name}: .*{why}"):
        DynamixelBackend(profile_from_dict(profile_dict), "/dev/null")


def test_profile_without_a_servo_map_is_refused(profile_dict):
    del profile_dict["servo_map"]
    with pytest.raises(BackendError, match="no servo_map"):
        DynamixelBackend(profile_from_dict(profile_dict), "/dev/null")


def test_joint_limits_beyond_a_servo_range_are_warned(profile_dict):
    profile_dict["joints"]["knee"] = {"min_deg": -40, "max_deg": 40, "source": "test"}
    b = DynamixelBackend(profile_from_dict(profile_dict), "/dev/null")
    assert any("servo 6 (right.knee)" in w and "clamped" in w for w in b.describe()["warnings"])


# ---------------------------------------------------------------------------------------------
# the tick: one sync write, reads spread over ticks


def _ticks_of_log(log):
    """Split the packet log into ticks: [(sync write packet, [read packets])]."""
    ticks = []
    for entry in log:
        p = entry.packet
        if p is None:
            continue
        if p.instruction == Instruction.SYNC_WRITE:
            ticks.append((p, []))
        elif p.instruction == Instruction.READ and ticks:
            ticks[-1][1].append(p)
    return ticks


@pytest.mark.parametrize("profile", [P1, p2_profile()], ids=["protocol1", "protocol2"])
def test_one_sync_write_per_tick_with_both_servos_of_each_pair(rig, profile):
    r = rig(profile)
    r.backend.open(STAND_RAD)
    start = len(r.chain.packet_log())
    model = get_model(profile.servo_map.servos[0].model)
    goal_field = model.field("goal_position")
    rng = np.random.default_rng(1)
    for k in range(12):
        q = STAND_RAD + rng.uniform(-0.05, 0.05, size=(2, 6))
        r.step(q)
        r.chain.sync()
        expected = r.backend.goal_ticks(q)
        states = r.chain.states()
        assert {i: st.goal_position_ticks for i, st in states.items()} == expected
        for leg in LEGS:
            for joint in ("hip_roll", "hip_pitch", "knee"):
                a, b = profile.servo_map.of_joint(leg, joint)
                assert states[a.id].goal_seq == states[b.id].goal_seq  # the pair: one packet
    ticks = _ticks_of_log(r.chain.packet_log()[start:])
    assert len(ticks) == 12
    for sync, _ in ticks:
        address, length, blocks = parse_sync_write(profile.servo_map.protocol, sync.params)
        assert (address, length) == (goal_field.address, goal_field.size)
        assert sorted(blocks) == sorted(profile.servo_map.ids)


@pytest.mark.parametrize("profile", [P1, p2_profile()], ids=["protocol1", "protocol2"])
def test_reads_are_spread_over_ticks_within_the_bus_budget(rig, profile):
    r = rig(profile)
    b = r.backend
    b.open(STAND_RAD)
    protocol = Protocol.of(profile.servo_map.protocol)
    start = len(r.chain.packet_log())
    measurements = r.steps(12)
    ticks = _ticks_of_log(r.chain.packet_log()[start:])
    head = 6 if protocol is Protocol.V1 else 11  # status packet bytes besides the data
    joints_of = {s.id: (s.leg_index, s.joint_index) for s in profile.servo_map.servos}
    seen = set()
    for (sync, reads), m in zip(ticks, measurements):
        wire = len(sync.encode()) + sum(len(p.encode()) + head + parse_read(protocol, p.params)[1] for p in reads)
        assert wire * 10 / 1e6 <= 2.5e-3 + 1e-12  # bytes x 10 bits at 1 Mbps
        assert 1 <= len(reads) < len(profile.servo_map.ids)
        read_joints = {joints_of[p.id] for p in reads}
        # both servos of a pair in the same tick; the joints read are the ones measured
        for li, ji in read_joints:
            ids = {s.id for s in profile.servo_map.of_joint(LEGS[li], JOINTS[ji])}
            assert ids <= {p.id for p in reads}
        measured = {(li, ji) for li in range(2) for ji in range(6) if np.isfinite(m.position_rad[li, ji])}
        assert measured <= read_joints  # (a read lost to a VM stall leaves its joint NaN)
        assert measured == {(li, ji) for li in range(2) for ji in range(6) if np.isfinite(m.current_a[li, ji])}
        seen |= measured
    assert len(seen) == 12  # every joint within a few ticks
    assert b.describe()["read_round_ticks"] <= 5


def test_position_only_reads_when_current_is_skipped(rig):
    r = rig(current_every=0)
    r.backend.open(STAND_RAD)
    start = len(r.chain.packet_log())
    ms = r.steps(4)
    reads = [p for _, rs in _ticks_of_log(r.chain.packet_log()[start:]) for p in rs]
    assert {parse_read(1, p.params) for p in reads} == {(36, 2)}
    assert all(np.isnan(m.current_a).all() for m in ms)
    assert len(reads) > 4 * 5  # cheaper reads: more of them per tick


# ---------------------------------------------------------------------------------------------
# motion and current


def test_measured_position_follows_the_goal_at_the_servo_speed_limit(rig):
    r = rig()
    r.backend.open(STAND_RAD)
    goal = STAND_RAD.copy()
    goal[0, KNEE] += 0.3
    track = []
    for _ in range(25):
        m = r.step(goal)
        if np.isfinite(m.position_rad[0, KNEE]):
            track.append((r.t, m.position_rad[0, KNEE]))
    speed = P1.actuators[KNEE].max_speed_rad_s  # no-load speed at 14.8 V through 1:3 [rad/s]
    t0 = track[0][0] - 0.01  # the goal was sent one tick before the first step's reads
    moving = [(t, q) for t, q in track if q < goal[0, KNEE] - 0.01]
    assert len(moving) >= 2
    for t, q in moving:
        assert q - STAND_RAD[0, KNEE] == pytest.approx(speed * (t - t0), abs=2e-3)
    assert track[-1][1] == pytest.approx(goal[0, KNEE], abs=1e-3)


def test_current_is_the_joint_sense_sum_over_the_pair(rig):
    r = rig()
    r.backend.open(STAND_RAD)
    kt = EX_106_PLUS.torque_constant_nm_per_a
    r.chain.set_loads({6: 2 * kt, 7: -2 * kt})  # each servo 2 A, the pair's directions are +1, -1
    ms = r.steps(6)
    knee = [m.current_a[0, KNEE] for m in ms if np.isfinite(m.current_a[0, KNEE])]
    assert knee and all(c == pytest.approx(4.0, abs=0.02) for c in knee)


# ---------------------------------------------------------------------------------------------
# faults: reported, never raised


def test_lost_replies_shorter_than_the_no_reply_time_are_tolerated(rig):
    r = rig(reply_timeout_ms=10.0)
    r.backend.open(STAND_RAD)
    r.chain.inject(6, Fault.DROP_REPLY, count=3)  # three reads in a row, within ~0.1 s (a host stall)
    ms = r.steps(30)
    assert all(m.faults == [] for m in ms)
    assert r.backend.stats["missed"] >= 3


@pytest.mark.parametrize("fault, code", [(Fault.DROP_REPLY, "no_reply"), (Fault.DISAPPEAR, "no_reply"),
                                         (Fault.CORRUPT_CHECKSUM, "checksum"), (Fault.PARTIAL_REPLY, "checksum")])
def test_a_servo_that_stops_answering_is_a_fault_until_it_answers_again(rig, fault, code):
    r = rig(retry_interval_s=0.05, reply_timeout_ms=10.0)
    r.backend.open(STAND_RAD)
    r.chain.inject(6, fault)
    ms = r.steps(40)
    first = next(k for k, m in enumerate(ms) if m.faults)
    assert codes(ms[first]) == {(code, 6)}
    assert ms[first].faults[0].joint == "right.knee"
    assert all(codes(m) == {(code, 6)} for m in ms[first:])  # the condition stays in every tick
    # the knee is still measured from its other servo
    assert any(np.isfinite(m.position_rad[0, KNEE]) for m in ms[first:])
    r.chain.clear_faults()
    ms = r.steps(12)
    assert ms[-1].faults == []


def test_error_bits_are_a_servo_error(rig):
    r = rig()
    r.backend.open(STAND_RAD)
    r.chain.inject(9, Fault.ERROR_BIT, error_bits=P1ErrorBit.OVERLOAD | P1ErrorBit.OVERHEATING)
    ms = r.steps(6)
    faults = [f for m in ms for f in m.faults]
    assert faults and {f.code for f in faults} == {"servo_error"}
    assert faults[0].servo_id == 9 and faults[0].joint == "right.ankle_roll"
    assert "OVERHEATING" in faults[0].message and "OVERLOAD" in faults[0].message
    r.chain.clear_faults()
    assert r.steps(6)[-1].faults == []


def test_a_real_overload_shutdown_is_a_servo_error(rig):
    r = rig()
    r.backend.open(STAND_RAD)
    r.chain.set_load(1, 12.0)  # above the EX-106+'s stall torque at 14.8 V (8.7 N m)
    ms = r.steps(6)
    faults = [f for m in ms for f in m.faults]
    assert faults and faults[0].code == "servo_error" and "OVERLOAD" in faults[0].message


def test_a_vanished_device_is_device_lost_without_an_exception(rig):
    r = rig()
    r.backend.open(STAND_RAD)
    r.steps(2)
    r.chain.stop()  # the pty goes away under the SDK
    for _ in range(3):
        m = r.backend.step(JointCommand(STAND_RAD), 0.01)
        assert [f.code for f in m.faults] == ["device_lost"]
        assert np.isnan(m.position_rad).all()
    r.backend.close()  # no exception either


def test_goals_beyond_the_servo_range_are_clamped_and_reported(rig):
    r = rig()
    b = r.backend
    b.open(STAND_RAD)
    goal = STAND_RAD.copy()
    goal[1, KNEE] = math.radians(100)  # past 0..82 deg: the servo range ends at 83.7 deg
    m = r.step(goal)
    assert codes(m) == {("goal_clamped", 16), ("goal_clamped", 17)}
    r.chain.sync()
    assert r.chain.state(16).goal_position_ticks == 0 and r.chain.state(17).goal_position_ticks == 4095
    assert r.step().faults == []  # back in range: cleared


def test_a_non_finite_goal_keeps_the_last_goal(rig):
    r = rig()
    r.backend.open(STAND_RAD)
    before = r.chain.state(1).goal_position_ticks
    goal = STAND_RAD.copy()
    goal[0, 0] = np.nan
    m = r.step(goal)
    assert codes(m) == {("bad_goal", 1)}
    r.chain.sync()
    assert r.chain.state(1).goal_position_ticks == before


def test_a_pair_that_disagrees_is_a_fault(rig):
    r = rig()
    r.backend.open(STAND_RAD)
    r.chain.write_register(7, "torque_enable", 0)  # servo 7 limp, and its horn turned by 30 deg
    r.chain.set_present_position(7, r.chain.state(7).position_ticks + math.radians(30) * EX_106_PLUS.ticks_per_rad)
    ms = r.steps(20)
    faults = [f for m in ms for f in m.faults]
    assert faults and faults[0].code == "pair_mismatch" and "6 and 7" in faults[0].message
    assert "10.0 deg" in faults[0].message  # 30 deg at the servo through 1:3


# ---------------------------------------------------------------------------------------------
# Protocol 2.0 specifics


def test_p2_opens_reads_the_current_block_and_reports_the_alert(rig):
    profile = p2_profile()
    r = rig(profile)
    m = r.backend.open(STAND_RAD)
    np.testing.assert_allclose(m.position_rad, STAND_RAD, atol=0.5 / MX_106_2.ticks_per_rad)
    start = len(r.chain.packet_log())
    r.chain.set_load(6, 2.0)
    ms = r.steps(6)
    reads = [p for _, rs in _ticks_of_log(r.chain.packet_log()[start:]) for p in rs]
    assert {parse_read(2, p.params) for p in reads} == {(126, 10)}  # present current .. present position
    knee = [x.current_a[0, KNEE] for x in ms if np.isfinite(x.current_a[0, KNEE])]
    assert knee and knee[0] == pytest.approx(2.0 / MX_106_2.torque_constant_nm_per_a, abs=0.01)
    r.chain.set_load(6, 20.0)  # overload: the 2.0 servo latches a hardware error and raises the alert bit
    ms = r.steps(6)
    faults = [f for x in ms for f in x.faults]
    assert faults and faults[0].code == "servo_error" and faults[0].servo_id == 6
    assert "alert" in faults[0].message and HardwareErrorBit.OVERLOAD.name in faults[0].message
    r.chain.inject(2, Fault.ERROR_BIT, error_bits=P2_ALERT, count=1)
    assert all(f.code == "servo_error" for x in r.steps(6) for f in x.faults)


def test_open_restores_status_replies_and_refuses_wheel_mode(rig):
    r = rig()
    r.chain.write_register(3, "status_return_level", 1)  # writes unanswered
    r.backend.open(STAND_RAD)
    assert r.chain.read_register(3, "status_return_level") == 2
    r.backend.close()
    r.chain.write_register(8, "cw_angle_limit", 0)
    r.chain.write_register(8, "ccw_angle_limit", 0)
    with pytest.raises(BackendError, match=r"servo 8 \(right.ankle_pitch\) is in wheel mode"):
        r.backend.open(STAND_RAD)


def test_replies_of_a_slow_bring_up_count_as_replies(rig):
    """The no-reply window starts at a servo's last bring-up reply, not at the start of open."""
    r = rig(at_stand=False, reply_timeout_ms=10.0)  # open drives to the stand pose: seconds of bus time
    b = r.backend
    measure = b._full_measurement

    def unplug_then_measure():  # servo 6 stops answering right after its last bring-up reply
        r.chain.inject(6, Fault.DISAPPEAR)
        return measure()

    b._full_measurement = unplug_then_measure
    b.open(STAND_RAD)
    last_reply = next(s for s in b.servos if s.id == 6).last_reply_s
    assert last_reply > 2 * b.options.no_reply_after_s  # the bring-up took longer than the no-reply window
    first = None
    for _ in range(60):
        if r.step().faults:
            first = r.t
            break
    assert first is not None and first - last_reply >= b.options.no_reply_after_s


# ---------------------------------------------------------------------------------------------
# the port: waiting for a reply


@pytest.fixture
def raw_pty():
    """A bare pty pair: the backend's port on the slave, the test writes the 'servo' bytes."""
    import os
    import tty

    from gaitdeck.hardware.backends.dynamixel_port import port_class

    master, slave = os.openpty()
    tty.setraw(master)
    port = port_class()(os.ttyname(slave))
    port.reply_timeout_ms = 5.0
    assert port.openPort()
    yield port, master
    port.closePort()
    os.close(master)
    os.close(slave)


def test_a_reply_that_came_while_the_reader_was_away_is_read_not_timed_out(raw_pty):
    """The SDK reads, then checks the deadline: descheduled between the two, it gave up on a reply
    that had come in the meantime (the stock PortHandler's isPacketTimeout is true here). The
    deadline counts only for a read that started after it."""
    import os
    import time

    port, master = raw_pty
    port.reply_timeout_ms = 200.0
    status = b"\xff\xff\x01\x02\x00\xfc"
    port.setPacketTimeout(6)
    os.write(master, status[:3])
    assert port.readPort(6) == status[:3]  # before the deadline: half a packet
    time.sleep(0.25)  # the reader is away past the deadline ...
    os.write(master, status[3:])  # ... while the rest comes in
    deadline = time.monotonic() + 5.0
    while port.getBytesAvailable() < 3 and time.monotonic() < deadline:
        time.sleep(0.001)
    assert not port.isPacketTimeout()  # the last read started before the deadline
    assert port.readPort(3) == status[3:]
    assert port.readPort(6) == b"" and port.isPacketTimeout()  # a read after the deadline, empty


def test_waiting_for_a_reply_sleeps_instead_of_spinning(raw_pty):
    import time

    port, _ = raw_pty
    port.reply_timeout_ms = 200.0
    cpu, wall = time.process_time(), time.monotonic()  # before the timeout starts (a preemption between)
    port.setPacketTimeout(6)
    while not port.readPort(6) and not port.isPacketTimeout():
        pass  # the SDK's receive loop
    assert time.monotonic() - wall >= 0.2
    assert time.process_time() - cpu < 0.05  # not a 200 ms spin (a spinning SDK takes ~0.2 s of CPU)
