"""The emulated servo chain (hardware/dynamixel/emulator) with the official dynamixel-sdk as client.

The SDK is unmodified and talks to the pty exactly as to a USB2Dynamixel; every expectation is
a value of the servo's e-manual control table or a result code of the SDK. Motion tests use the
chain's manual clock (exact); one test runs on the wall clock. Waits poll with deadlines.
"""

import math
import time

import pytest

import dynamixel_sdk as sdk
from gaitdeck.hardware.backends.dynamixel_port import port_class
from gaitdeck.hardware.dynamixel.emulator import (
    BusEmulator, ChainConfig, ChainConfigError, ChainStateError, Fault, ServoChain, ServoSpec, UnknownServoError,
)
from gaitdeck.hardware.dynamixel.instructions import read_params, sync_write_params, write_params
from gaitdeck.hardware.dynamixel.models import EX_106_PLUS, MX_106_2, RX_28, RX_64, UnknownModelError, get_model
from gaitdeck.hardware.dynamixel.packets import (
    BROADCAST_ID, P2_ALERT, HardwareErrorBit, Instruction, InstructionPacket, P1ErrorBit, P2Error, PacketStream,
    Protocol, StatusPacket, to_le,
)
from tests.support.waiting import wait_until

OK, TIMEOUT, CORRUPT = sdk.COMM_SUCCESS, sdk.COMM_RX_TIMEOUT, sdk.COMM_RX_CORRUPT

# CHARLI-2 style: 2 and 3 are the two synchronized EX-106+ of one joint; plus the RX models
P1_SERVOS = {1: "EX-106+", 2: "EX-106+", 3: "EX-106+", 4: "EX-106+", 10: "RX-64", 11: "RX-28"}
P2_SERVOS = {1: "MX-106(2.0)", 2: "MX-106(2.0)", 3: "MX-106(2.0)", 4: "MX-106(2.0)"}


class Patient:
    """dynamixel_sdk's packet handler, retrying a transaction that timed out for no reason of its own.

    The port is the bridge's (``open_port``): the SDK's PortHandler with a race-free deadline and a
    wait that sleeps. A reply can still come past the SDK's ~34 ms on a loaded host (the kernel
    moves pty bytes through a work queue; the test process itself may be descheduled). Tests whose
    subject is not a timeout go through this wrapper; it waits for the emulator to catch up,
    clears the port and retries (at most twice). Tests that expect a timeout use ``ph.raw``.
    ``stalls`` counts the retries.
    """

    RETRIED = ("ping", "action", "reboot", "factoryReset", "clearMultiTurn")

    def __init__(self, raw, chain, port):
        self.raw, self.chain, self.port = raw, chain, port
        self.stalls = 0

    def _retry(self, fn, *args):
        for attempt in range(3):
            result = fn(*args)
            comm = result if isinstance(result, int) else result[1] if len(result) == 3 else result[0]
            if comm != TIMEOUT or attempt == 2:
                return result
            self.stalls += 1
            self.chain.sync()
            self.port.clearPort()
        return result

    def __getattr__(self, name):
        fn = getattr(self.raw, name)
        if name.endswith("TxRx") or name in self.RETRIED:
            return lambda *args: self._retry(fn, *args)
        return fn

    def group(self, group):
        """txRxPacket of a GroupSyncRead / GroupBulkRead, with the same patience."""
        return self._retry(group.txRxPacket)


def receive_status(port, protocol, timeout_s=1.0):
    """The next status packet on the port, polled with a deadline (not the SDK's 34 ms)."""
    stream = PacketStream(protocol, "status")
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for item in stream.feed(port.readPort(64)):
            if isinstance(item, StatusPacket):
                return item
        time.sleep(0.0005)
    raise AssertionError(f"no status packet within {timeout_s} s")


def open_port(chain, baud=1_000_000):
    """The SDK's port as the bridge opens it (the SDK's ~34 ms reply timeout, its race fixed)."""
    port = port_class()(chain.device_path)
    assert port.openPort()
    assert port.setBaudRate(baud)
    return port


def ok(result):
    """(value, comm_result, error) of an SDK read -> value, asserting success and no error."""
    value, comm, error = result
    assert (comm, error) == (OK, 0), (comm, error)
    return value


def _chain_on_a_port(servos, protocol: float):
    """A chain on a manual clock, an SDK port on its pty and a patient packet handler."""
    with ServoChain(servos, manual_clock=True) as chain:
        port = open_port(chain)
        yield chain, port, Patient(sdk.PacketHandler(protocol), chain, port)
        port.closePort()


@pytest.fixture(scope="module")
def p1():
    yield from _chain_on_a_port(P1_SERVOS, 1.0)


@pytest.fixture(scope="module")
def p2():
    yield from _chain_on_a_port(P2_SERVOS, 2.0)


def _fresh(bus):
    chain, port, _ = bus
    chain.reset()
    port.clearPort()
    return bus


@pytest.fixture
def bus1(p1):
    return _fresh(p1)


@pytest.fixture
def bus2(p2):
    return _fresh(p2)


# ---------------------------------------------------------------------------------------------
# Protocol 1.0: ping, read, write


def test_p1_ping_reports_model_numbers(bus1):
    chain, port, ph = bus1
    assert ok(ph.ping(port, 1)) == EX_106_PLUS.model_number == 107
    assert ok(ph.ping(port, 10)) == RX_64.model_number == 64
    assert ok(ph.ping(port, 11)) == RX_28.model_number == 28
    assert ph.raw.ping(port, 99)[1] == TIMEOUT


def test_p1_read_sizes(bus1):
    chain, port, ph = bus1
    assert ok(ph.read1ByteTxRx(port, 3, 3)) == 3  # ID
    assert ok(ph.read2ByteTxRx(port, 1, 0)) == 107  # model number
    assert ok(ph.read1ByteTxRx(port, 1, 5)) == 0  # return delay set to 0 by the chain (factory: 250)
    assert ok(ph.read1ByteTxRx(port, 1, 4)) == 1  # baud rate register for 1 Mbps
    assert ok(ph.read2ByteTxRx(port, 1, 8)) == 4095 and ok(ph.read2ByteTxRx(port, 10, 8)) == 1023
    # goal position + moving speed as one double word; power-on goal is the center tick
    assert ok(ph.read4ByteTxRx(port, 1, 30)) == 2048 and ok(ph.read2ByteTxRx(port, 11, 36)) == 512
    assert ok(ph.read1ByteTxRx(port, 1, 42)) == 185  # 18.5 V
    assert ok(ph.read1ByteTxRx(port, 1, 43)) == 30  # degC
    assert ok(ph.read2ByteTxRx(port, 1, 34)) == 1023  # torque limit = max torque
    assert ok(ph.read2ByteTxRx(port, 1, 56)) == 512  # sensed current 0 A


def test_p1_write_sizes(bus1):
    chain, port, ph = bus1
    assert ph.write1ByteTxRx(port, 1, 24, 1) == (OK, 0)
    assert ph.write2ByteTxRx(port, 1, 30, 3000) == (OK, 0)
    assert ph.write4ByteTxRx(port, 2, 30, 1000 | 300 << 16) == (OK, 0)  # goal and speed together
    assert ok(ph.read2ByteTxRx(port, 2, 32)) == 300
    s1, s2 = chain.state(1), chain.state(2)
    assert s1.torque_enabled and s1.goal_position_ticks == 3000
    assert s2.goal_position_ticks == 1000 and not s2.torque_enabled
    assert chain.read_register(2, "speed_limit") == 300


def test_p1_access_rules(bus1):
    chain, port, ph = bus1
    # read-only: Present Position. 1.0 has no access error bit: the Range Error bit, nothing written
    assert ph.write2ByteTxRx(port, 1, 36, 100) == (OK, P1ErrorBit.RANGE)
    assert ok(ph.read2ByteTxRx(port, 1, 36)) == 2048
    # out of the item's range
    assert ph.write1ByteTxRx(port, 1, 24, 2) == (OK, P1ErrorBit.RANGE)
    assert ph.write2ByteTxRx(port, 1, 32, 3000) == (OK, P1ErrorBit.RANGE)
    assert ph.write2ByteTxRx(port, 10, 30, 1024) == (OK, P1ErrorBit.ANGLE_LIMIT)  # RX: past CCW limit 1023
    # goal outside CW/CCW angle limits: Angle Limit Error, goal unchanged
    assert ph.write2ByteTxRx(port, 1, 6, 1000) == (OK, 0)  # EEPROM, torque off
    assert ph.write2ByteTxRx(port, 1, 30, 500) == (OK, P1ErrorBit.ANGLE_LIMIT)
    assert chain.state(1).goal_position_ticks == 2048
    # Lock (47) protects the EEPROM
    assert ph.write1ByteTxRx(port, 4, 47, 1) == (OK, 0)
    assert ph.write1ByteTxRx(port, 4, 3, 9) == (OK, P1ErrorBit.RANGE)
    assert ok(ph.ping(port, 4)) == 107
    # the refusal is atomic: goal + a read-only byte in one write changes nothing
    assert ph.writeTxRx(port, 1, 35, 3, [0x03, 0x10, 0x00]) == (OK, P1ErrorBit.RANGE)
    assert chain.read_register(1, "torque_limit") == 1023


def test_p1_lock_stays_set_until_power_off(bus1):
    """EX-106+ e-manual, Lock (47): 'If Lock is set to 1, the power must be turned off and then
    turned on again to change into 0.'"""
    chain, port, ph = bus1
    assert ph.write1ByteTxRx(port, 1, 47, 1) == (OK, 0)
    assert ph.write1ByteTxRx(port, 1, 47, 0) == (OK, 0)  # the manual names no error for it
    assert ok(ph.read1ByteTxRx(port, 1, 47)) == 1  # ... and Lock is still 1
    assert ph.write1ByteTxRx(port, 1, 5, 10) == (OK, P1ErrorBit.RANGE)  # EEPROM still locked
    assert ph.writeTxRx(port, 1, 47, 3, [0, 0x40, 0]) == (OK, 0)  # Lock + Punch in one write
    assert ok(ph.read1ByteTxRx(port, 1, 47)) == 1 and ok(ph.read2ByteTxRx(port, 1, 48)) == 0x40
    chain.reset()  # power off and on
    assert ok(ph.read1ByteTxRx(port, 1, 47)) == 0
    assert ph.write1ByteTxRx(port, 1, 5, 10) == (OK, 0)


def test_p1_broadcast_ping_gets_no_status_packet(bus1):
    """Protocol 1.0 e-manual (EX-106+ page, Status Return Level): 'When Instruction Packet is
    Broadcast ID, Status Packet is not returned regardless of Status Return Level.' PING is
    answered at every level, but not to the broadcast ID (the SDK's 1.0 broadcastPing is
    COMM_NOT_AVAILABLE for that reason). 2.0 differs: see test_p2_broadcast_ping."""
    chain, port, ph = bus1
    assert ph.raw.broadcastPing(port) == (None, sdk.COMM_NOT_AVAILABLE)
    queued = chain.stats().replies_queued
    port.writePort(InstructionPacket(Protocol.V1, BROADCAST_ID, Instruction.PING).encode())
    chain.sync()  # the emulator has the packet and has sent whatever it answers
    assert chain.stats().packets.get("PING") == 1
    assert chain.stats().replies_queued == queued
    time.sleep(0.05)
    assert port.getBytesAvailable() == 0
    assert ok(ph.ping(port, 1)) == 107  # a unicast PING is answered


def test_p1_goal_beyond_the_angle_limits_is_the_angle_limit_error(bus1):
    """Protocol 1.0 e-manual, Status Packet Error bit 1: 'When Goal Position is written out of the
    range from CW Angle Limit to CCW Angle Limit'; EX-106+ Goal Position (30): 'If Goal Position is
    out of the range, Angle Limit Error Bit (Bit1) of Status Packet is returned as 1'. That holds
    past the position range too (4096 > CCW Angle Limit 4095): Angle Limit, not Range (bit 3)."""
    chain, port, ph = bus1
    assert ph.write2ByteTxRx(port, 1, 30, 4096) == (OK, P1ErrorBit.ANGLE_LIMIT)
    assert ph.write2ByteTxRx(port, 1, 30, 0xFFFF) == (OK, P1ErrorBit.ANGLE_LIMIT)
    assert chain.state(1).goal_position_ticks == 2048  # refused: nothing written
    assert ph.write2ByteTxRx(port, 1, 30, 4095) == (OK, 0)  # at CCW Angle Limit: fine
    assert ph.write2ByteTxRx(port, 1, 32, 2048) == (OK, P1ErrorBit.RANGE)  # other items: Range as before


def test_p1_id_change_moves_the_servo(bus1):
    chain, port, ph = bus1
    assert ph.write1ByteTxRx(port, 4, 3, 20) == (OK, 0)
    assert ph.raw.ping(port, 4)[1] == TIMEOUT
    assert ok(ph.ping(port, 20)) == 107
    assert 20 in chain.ids and 4 not in chain.ids


# ---------------------------------------------------------------------------------------------
# Protocol 1.0: sync write, motion


def test_p1_sync_write_reaches_every_servo_and_both_of_a_pair_together(bus1):
    chain, port, ph = bus1
    assert ph.write2ByteTxRx(port, 1, 30, 2100) == (OK, 0)  # a unicast write first
    seq_before = chain.state(1).goal_seq
    group = sdk.GroupSyncWrite(port, ph, 30, 4)  # goal position + moving speed
    goals = {1: 1500, 2: 2500, 3: 2500, 4: 3000, 10: 700}
    for dxl_id, goal in goals.items():
        assert group.addParam(dxl_id, list(to_le(goal, 2) + to_le(200, 2)))
    assert group.txPacket() == OK
    chain.sync()  # no reply to a broadcast: wait until the emulator has it
    states = chain.states()
    for dxl_id, goal in goals.items():
        assert states[dxl_id].goal_position_ticks == goal
        assert chain.read_register(dxl_id, "moving_speed") == 200
    assert states[11].goal_position_ticks == 512  # not in the packet: untouched
    # the pair's goals arrived in one packet
    assert states[2].goal_seq == states[3].goal_seq != seq_before
    last = chain.packet_log(1)[0].packet
    assert last.instruction == Instruction.SYNC_WRITE and last.id == BROADCAST_ID


def test_p1_goal_tracking_at_the_speed_limit(bus1):
    chain, port, ph = bus1
    assert ph.write1ByteTxRx(port, 1, 24, 1) == (OK, 0)
    assert ph.write2ByteTxRx(port, 1, 32, 100) == (OK, 0)  # 100 x 0.111 rpm
    assert ph.write2ByteTxRx(port, 1, 30, 3048) == (OK, 0)
    speed_ticks_s = 100 * 0.111 * 2 * math.pi / 60 * EX_106_PLUS.ticks_per_rad
    assert ok(ph.read2ByteTxRx(port, 1, 36)) == 2048  # manual clock: nothing moved yet
    chain.advance(0.5)
    assert ok(ph.read2ByteTxRx(port, 1, 36)) == round(2048 + 0.5 * speed_ticks_s)
    assert ok(ph.read2ByteTxRx(port, 1, 38)) == 100  # present speed, CCW
    assert ok(ph.read1ByteTxRx(port, 1, 46)) == 1  # moving
    chain.advance(1.0)
    assert ok(ph.read2ByteTxRx(port, 1, 36)) == 3048
    assert ok(ph.read2ByteTxRx(port, 1, 38)) == 0 and ok(ph.read1ByteTxRx(port, 1, 46)) == 0
    # back down at moving speed 0: the motor's no-load speed (91 rpm at 18.5 V), CW bit set
    assert ph.write2ByteTxRx(port, 1, 32, 0) == (OK, 0)
    assert ph.write2ByteTxRx(port, 1, 30, 1048) == (OK, 0)
    chain.advance(0.05)
    no_load = EX_106_PLUS.no_load_speed_rad_s * EX_106_PLUS.ticks_per_rad
    assert ok(ph.read2ByteTxRx(port, 1, 36)) == round(3048 - 0.05 * no_load)
    assert ok(ph.read2ByteTxRx(port, 1, 38)) == 0x400 | round(91 / 0.111)
    # torque off (servo 2 never had it on): the servo does not track
    assert ph.write2ByteTxRx(port, 2, 30, 3000) == (OK, 0)
    chain.advance(1.0)
    assert ok(ph.read2ByteTxRx(port, 2, 36)) == 2048


def test_p1_load_slows_the_servo_on_its_motor_line(bus1):
    chain, port, ph = bus1
    chain.set_load(1, EX_106_PLUS.stall_torque_nm / 2)
    assert ph.write1ByteTxRx(port, 1, 24, 1) == (OK, 0)
    assert ph.write2ByteTxRx(port, 1, 30, 3048) == (OK, 0)
    chain.advance(0.05)
    half = EX_106_PLUS.no_load_speed_rad_s / 2
    assert chain.state(1).velocity_rad_s == pytest.approx(half)
    assert ok(ph.read2ByteTxRx(port, 1, 36)) == round(2048 + 0.05 * half * EX_106_PLUS.ticks_per_rad)


def test_p1_goal_tracking_on_the_wall_clock():
    with ServoChain({1: "EX-106+"}) as chain:
        port = open_port(chain)
        ph = Patient(sdk.PacketHandler(1.0), chain, port)
        assert ph.write1ByteTxRx(port, 1, 24, 1) == (OK, 0)
        assert ph.write2ByteTxRx(port, 1, 32, 200) == (OK, 0)
        t0 = time.monotonic()
        assert ph.write2ByteTxRx(port, 1, 30, 2648) == (OK, 0)
        expected_s = 600 / (200 * 0.111 * 2 * math.pi / 60 * EX_106_PLUS.ticks_per_rad)
        seen = [2048]
        deadline = t0 + 3.0
        while seen[-1] != 2648:
            assert time.monotonic() < deadline, seen[-5:]
            time.sleep(0.002)
            value, comm, error = ph.read2ByteTxRx(port, 1, 36)
            if comm != TIMEOUT:  # this test is about motion: a read lost to a VM stall is retried
                assert (comm, error) == (OK, 0)
                seen.append(value)
        elapsed = time.monotonic() - t0
        assert seen == sorted(seen)  # monotonic toward the goal
        assert 0.95 * expected_s <= elapsed <= expected_s + 1.0
        port.closePort()


def test_p1_reg_write_and_action(bus1):
    chain, port, ph = bus1
    assert ph.regWriteTxRx(port, 2, 30, 2, list(to_le(2200, 2))) == (OK, 0)
    assert ph.regWriteTxRx(port, 3, 30, 2, list(to_le(2200, 2))) == (OK, 0)
    assert ok(ph.read1ByteTxRx(port, 2, 44)) == 1  # registered
    assert chain.state(2).goal_position_ticks == 2048
    assert ph.action(port, BROADCAST_ID) == OK
    chain.sync()
    s2, s3 = chain.state(2), chain.state(3)
    assert s2.goal_position_ticks == 2200 and s2.goal_seq == s3.goal_seq and not s2.registered
    # ACTION without a registered instruction: Instruction Error
    assert ph.action(port, 2) == OK
    assert ph.regWriteTxRx(port, 2, 36, 2, [0, 0])[1] == P1ErrorBit.RANGE  # read-only, refused at once


def test_p1_factory_reset_is_refused(bus1):
    chain, port, ph = bus1
    assert ph.factoryReset(port, 1) == (OK, P1ErrorBit.INSTRUCTION)
    assert ok(ph.ping(port, 1)) == 107 and ok(ph.read1ByteTxRx(port, 1, 4)) == 1
    assert chain.stats().ignored.get("FACTORY_RESET refused") == 1


def test_p1_factory_reset_when_allowed_goes_to_57600_baud():
    with ServoChain({5: "EX-106+"}, allow_factory_reset=True) as chain:
        port = open_port(chain)
        ph = Patient(sdk.PacketHandler(1.0), chain, port)
        # not idempotent, so not retried: a VM stall may only delay the reply past the SDK's timeout
        assert ph.raw.factoryReset(port, 5) in ((OK, 0), (TIMEOUT, 0))
        chain.sync()
        assert ph.raw.ping(port, 5)[1] == TIMEOUT and ph.raw.ping(port, 1)[1] == TIMEOUT  # it now speaks 57600
        assert port.setBaudRate(57600)  # the emulator reads the rate the SDK set on the pty
        assert ok(ph.ping(port, 1)) == 107  # factory ID 1
        assert ok(ph.read1ByteTxRx(port, 1, 5)) == 250  # factory return delay
        port.closePort()


def test_p1_status_return_level(bus1):
    chain, port, ph = bus1
    chain.write_register(4, "status_return_level", 1)  # only READ (and PING) answer
    assert ph.raw.write2ByteTxRx(port, 4, 30, 2100) == (TIMEOUT, 0)
    assert chain.state(4).goal_position_ticks == 2100  # executed, just not answered
    assert ok(ph.read2ByteTxRx(port, 4, 30)) == 2100
    chain.write_register(4, "status_return_level", 0)  # only PING answers
    assert ph.raw.read2ByteTxRx(port, 4, 30)[1] == TIMEOUT
    ping = [0, 0, 4, 2, Instruction.PING, 0]
    _, comm, error = ph.txRxPacket(port, ping)
    assert (comm, error) == (OK, 0)


def test_p1_return_delay_is_honoured(bus1):
    chain, port, ph = bus1
    chain.write_register(1, "return_delay_time", 250)  # the factory 500 us

    def fastest(dxl_id):
        best = math.inf
        for _ in range(30):
            t0 = time.perf_counter()
            ok(ph.read2ByteTxRx(port, dxl_id, 36))
            best = min(best, time.perf_counter() - t0)
        return best

    assert fastest(1) >= 500e-6  # never earlier than the return delay
    assert fastest(2) < fastest(1)


# ---------------------------------------------------------------------------------------------
# Protocol 1.0: load, current, errors


def test_p1_current_and_load_from_the_load_torque(bus1):
    chain, port, ph = bus1
    assert ph.write1ByteTxRx(port, 1, 24, 1) == (OK, 0)
    kt = EX_106_PLUS.torque_constant_nm_per_a  # 10.9 N m / 7 A
    chain.set_load(1, 2.0 * kt)  # 2 A, counter-clockwise
    assert ok(ph.read2ByteTxRx(port, 1, 56)) == 512 - 200  # 10 mA units, below 512 = CCW
    assert ok(ph.read2ByteTxRx(port, 1, 40)) == round(2.0 * kt / 10.9 * 1023)
    assert chain.state(1).current_a == pytest.approx(2.0)
    chain.set_load(1, -1.0 * kt)
    assert ok(ph.read2ByteTxRx(port, 1, 56)) == 612
    assert ok(ph.read2ByteTxRx(port, 1, 40)) == 0x400 | round(kt / 10.9 * 1023)  # bit 10: CW
    assert EX_106_PLUS.current_raw_to_a(612) == pytest.approx(-1.0)
    # torque off: no current, no load
    assert ph.write1ByteTxRx(port, 1, 24, 0) == (OK, 0)
    assert ok(ph.read2ByteTxRx(port, 1, 56)) == 512 and ok(ph.read2ByteTxRx(port, 1, 40)) == 0


def test_p1_overload_shuts_the_servo_down(bus1):
    chain, port, ph = bus1
    assert ph.write1ByteTxRx(port, 1, 24, 1) == (OK, 0)
    assert ph.write2ByteTxRx(port, 1, 34, 512) == (OK, 0)  # half the stall torque
    chain.set_load(1, 6.0)  # above 10.9 x 512 / 1023
    value, comm, error = ph.read2ByteTxRx(port, 1, 34)
    assert comm == OK and error & P1ErrorBit.OVERLOAD
    assert value == 0  # Alarm Shutdown (18) = 36 includes overload: Torque Limit forced to 0
    assert chain.state(1).shut_down
    assert ph.write2ByteTxRx(port, 1, 30, 3000)[1] & P1ErrorBit.OVERLOAD  # goal taken, servo limp
    chain.advance(1.0)
    assert ph.read2ByteTxRx(port, 1, 36) == (2048, OK, P1ErrorBit.OVERLOAD)  # still loaded, still limp
    chain.set_load(1, 0.0)
    assert ph.write2ByteTxRx(port, 1, 34, 1023) == (OK, 0)  # the manual's way back
    chain.advance(1.0)
    assert ok_pos(ph, port, 1) == 3000


def ok_pos(ph, port, dxl_id):
    return ok(ph.read2ByteTxRx(port, dxl_id, 36))


def test_p1_temperature_and_voltage_errors(bus1):
    chain, port, ph = bus1
    chain.set_temperature(2, 85.0)  # above Temperature Limit (11) = 80
    _, comm, error = ph.ping(port, 2)
    assert comm == OK and error == P1ErrorBit.OVERHEATING
    assert ok(ph.read1ByteTxRx(port, 3, 43)) == 30
    assert chain.read_register(2, "torque_limit") == 0  # overheating is in Shutdown (36) too
    chain.set_voltage(25.0, 3)  # above Max Voltage Limit (13) = 240 (24.0 V)
    value, comm, error = ph.read1ByteTxRx(port, 3, 42)
    assert (value, comm, error) == (250, OK, P1ErrorBit.INPUT_VOLTAGE)
    assert chain.read_register(3, "torque_limit") == 1023  # voltage is not in Shutdown (36)


# ---------------------------------------------------------------------------------------------
# Protocol 1.0: faults as the SDK sees them


def test_fault_drop_reply(bus1):
    chain, port, ph = bus1
    chain.inject(1, Fault.DROP_REPLY, count=1)
    assert ph.raw.write2ByteTxRx(port, 1, 30, 2222) == (TIMEOUT, 0)
    assert chain.state(1).goal_position_ticks == 2222  # executed, the reply was lost
    assert ok(ph.read2ByteTxRx(port, 1, 30)) == 2222  # count=1: next one fine
    assert chain.stats().replies_dropped == 1


def test_fault_corrupt_and_partial_replies(bus1):
    chain, port, ph = bus1
    chain.inject(1, Fault.CORRUPT_CHECKSUM, count=1)
    assert ph.raw.read2ByteTxRx(port, 1, 36)[1] == CORRUPT
    chain.inject(2, Fault.PARTIAL_REPLY, count=1)
    assert ph.raw.read2ByteTxRx(port, 2, 36)[1] == CORRUPT
    assert ok(ph.read2ByteTxRx(port, 1, 36)) == ok(ph.read2ByteTxRx(port, 2, 36)) == 2048


def test_fault_late_reply(bus1):
    chain, port, ph = bus1
    chain.inject(1, Fault.LATE_REPLY, count=1, delay_s=0.004)  # within the SDK's ~34 ms timeout
    t0 = time.perf_counter()
    assert ok(ph.read2ByteTxRx(port, 1, 36)) == 2048
    assert time.perf_counter() - t0 >= 0.004
    chain.inject(1, Fault.LATE_REPLY, count=1, delay_s=0.08)  # beyond it
    delivered = chain.stats().replies_delivered
    assert ph.raw.read2ByteTxRx(port, 1, 36)[1] == TIMEOUT
    wait_until(lambda: chain.stats().replies_delivered > delivered, 2.0, "the late reply", poll_s=0.001)
    assert ok(ph.read2ByteTxRx(port, 1, 0)) == 107  # the stale reply is flushed before the next transaction


def test_fault_noise_error_bits_and_probability(bus1):
    chain, port, ph = bus1
    chain.inject(1, Fault.NOISE, count=1, noise=b"\x00\xff\x13\xff")
    assert ok(ph.read2ByteTxRx(port, 1, 36)) == 2048  # the SDK skips garbage before the header
    chain.inject(2, Fault.ERROR_BIT, count=2, error_bits=P1ErrorBit.OVERLOAD)
    assert ph.read2ByteTxRx(port, 2, 36) == (2048, OK, P1ErrorBit.OVERLOAD)
    assert ph.read2ByteTxRx(port, 2, 36) == (2048, OK, P1ErrorBit.OVERLOAD)
    assert ph.read2ByteTxRx(port, 2, 36) == (2048, OK, 0)
    assert not chain.state(2).shut_down  # a lying status, nothing else
    chain.inject(3, Fault.DROP_REPLY, probability=0.5)  # seeded: repeatable
    results = [ph.raw.read2ByteTxRx(port, 3, 36)[1] for _ in range(20)]
    assert 0 < results.count(TIMEOUT) < 20 and set(results) == {OK, TIMEOUT}
    chain.clear_faults(3)
    assert ok(ph.read2ByteTxRx(port, 3, 36)) == 2048


def test_fault_disappear(bus1):
    chain, port, ph = bus1
    chain.inject(2, Fault.DISAPPEAR)
    assert ph.raw.ping(port, 2)[1] == TIMEOUT
    group = sdk.GroupSyncWrite(port, ph, 30, 2)
    group.addParam(2, list(to_le(1000, 2)))
    group.addParam(3, list(to_le(1000, 2)))
    assert group.txPacket() == OK
    chain.sync()
    assert chain.state(3).goal_position_ticks == 1000
    assert chain.state(2).goal_position_ticks == 2048  # unplugged: it heard nothing
    chain.clear_faults()
    assert ok(ph.ping(port, 2)) == 107


def test_p1_bulk_read_is_not_for_these_servos(bus1):
    chain, port, ph = bus1
    group = sdk.GroupBulkRead(port, ph)
    group.addParam(1, 36, 2)
    with pytest.raises(TypeError):  # SDK regression, see test_packets
        group.txRxPacket()
    port.is_using = False
    # sent by hand, the EX / RX servos ignore it (no BULK_READ in their instruction set)
    pkt = InstructionPacket(Protocol.V1, BROADCAST_ID, Instruction.BULK_READ, bytes((0, 2, 1, 36))).encode()
    port.writePort(pkt)
    chain.sync()
    assert chain.stats().packets.get("BULK_READ") == 1
    assert chain.stats().ignored == {"BULK_READ not supported by these models": 1}
    assert ok(ph.ping(port, 1)) == 107


# ---------------------------------------------------------------------------------------------
# Protocol 1.0: robustness of the line


def test_garbage_before_an_instruction(bus1):
    chain, port, ph = bus1
    port.writePort(b"\x00\x13\xff\xff\xff\x42")
    assert ok(ph.read2ByteTxRx(port, 1, 0)) == 107
    assert chain.stats().discarded_bytes >= 5


def test_instruction_split_across_writes():
    # the halves must come within the inter-byte timeout; a loaded host can hold the test longer
    # than the default 10 ms between them (the subject here is reassembly: see the next test)
    with ServoChain({1: "EX-106+"}, inter_byte_timeout_s=5.0) as chain:
        port = open_port(chain)
        wire = InstructionPacket(Protocol.V1, 1, Instruction.READ, read_params(1, 0, 2)).encode()
        port.writePort(wire[:4])
        chain.sync()
        assert chain.stats().bytes_in == 4
        assert chain.stats().replies_queued == 0
        port.writePort(wire[4:])
        assert receive_status(port, Protocol.V1) == StatusPacket(Protocol.V1, 1, 0, to_le(107, 2))
        port.closePort()


def test_noise_that_looks_like_a_header_delays_but_does_not_lose_the_next_packet(bus1):
    chain, port, ph = bus1
    port.writePort(b"\xff\xff\x05\x30\x02")  # a header announcing 0x30 bytes that never come
    t0 = time.perf_counter()
    assert ok(ph.read2ByteTxRx(port, 1, 0)) == 107  # answered after the inter-byte timeout (10 ms)
    assert time.perf_counter() - t0 >= 0.01
    assert chain.stats().resyncs >= 1


def test_corrupt_instruction_gets_a_checksum_error(bus1):
    chain, port, ph = bus1
    wire = bytearray(InstructionPacket(Protocol.V1, 2, Instruction.READ, read_params(1, 36, 2)).encode())
    wire[-1] ^= 0x0F
    port.writePort(bytes(wire))
    assert receive_status(port, Protocol.V1) == StatusPacket(Protocol.V1, 2, P1ErrorBit.CHECKSUM)
    assert chain.stats().corrupt_packets == 1


def test_pty_facts_for_the_bridge(bus1):
    chain, port, ph = bus1
    assert not port.setBaudRate(1_234_567)  # the SDK refuses a non-standard rate (no custom-baud ioctl)
    assert port.getBaudRate() == 1_000_000
    with pytest.raises(ValueError, match="ASYNC_LOW_LATENCY"):  # pyserial's low-latency ioctl fails on a pty
        port.ser.set_low_latency_mode(True)
    assert ok(ph.ping(port, 1)) == 107


def test_wrong_baud_rate_gets_no_answer(bus1):
    chain, port, ph = bus1
    assert port.setBaudRate(57600)
    assert ph.raw.ping(port, 1)[1] == TIMEOUT
    assert port.setBaudRate(1_000_000)
    assert ok(ph.ping(port, 1)) == 107


# ---------------------------------------------------------------------------------------------
# Protocol 2.0


def test_p2_ping_read_write(bus2):
    chain, port, ph = bus2
    assert ok(ph.ping(port, 1)) == MX_106_2.model_number == 321
    assert ph.raw.ping(port, 9)[1] == TIMEOUT
    assert ok(ph.read1ByteTxRx(port, 2, 7)) == 2  # ID
    assert ok(ph.read2ByteTxRx(port, 1, 0)) == 321
    assert ok(ph.read4ByteTxRx(port, 1, 132)) == 2048
    assert ok(ph.read2ByteTxRx(port, 1, 144)) == 120  # 12.0 V
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (OK, 0)
    assert ph.write4ByteTxRx(port, 1, 112, 50) == (OK, 0)  # profile velocity
    assert ph.write4ByteTxRx(port, 1, 116, 2848) == (OK, 0)
    chain.advance(0.5)
    speed = 50 * 0.229 * 2 * math.pi / 60 * MX_106_2.ticks_per_rad
    assert ok(ph.read4ByteTxRx(port, 1, 132)) == round(2048 + 0.5 * speed)
    assert ok(ph.read4ByteTxRx(port, 1, 128)) == 50  # present velocity
    assert ok(ph.read1ByteTxRx(port, 1, 122)) == 1
    # backwards: negative present velocity as a two's complement dword
    assert ph.write1ByteTxRx(port, 2, 64, 1) == (OK, 0)
    assert ph.write4ByteTxRx(port, 2, 116, 1000) == (OK, 0)
    chain.advance(0.01)
    assert ok(ph.read4ByteTxRx(port, 2, 128)) == (-round(45 / 0.229)) & 0xFFFFFFFF


def test_p2_access_rules(bus2):
    chain, port, ph = bus2
    assert ph.write4ByteTxRx(port, 1, 44, 100) == (OK, 0)  # EEPROM, torque off: fine
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (OK, 0)
    assert ph.write4ByteTxRx(port, 1, 44, 200) == (OK, P2Error.ACCESS)  # EEPROM locked by torque
    assert ph.write4ByteTxRx(port, 1, 132, 5) == (OK, P2Error.ACCESS)  # read-only
    assert ph.write2ByteTxRx(port, 1, 116, 5) == (OK, P2Error.DATA_LENGTH)  # half of a 4-byte item
    assert ph.write4ByteTxRx(port, 1, 116, 5000) == (OK, P2Error.DATA_LIMIT)  # beyond Max Position Limit
    assert ph.write1ByteTxRx(port, 1, 65, 2) == (OK, P2Error.DATA_RANGE)
    assert ph.write1ByteTxRx(port, 1, 66, 0) == (OK, P2Error.ACCESS)  # undefined address
    _, comm, error = ph.readTxRx(port, 1, 146, 4)  # past the end of the table: a status without data
    assert (comm, error) == (OK, P2Error.ACCESS)
    assert chain.read_register(1, "velocity_limit") == 100


def test_p2_sync_write_sync_read_bulk_read(bus2):
    chain, port, ph = bus2
    for dxl_id in P2_SERVOS:
        assert ph.write1ByteTxRx(port, dxl_id, 64, 1) == (OK, 0)
    group = sdk.GroupSyncWrite(port, ph, 116, 4)
    goals = {1: 1000, 2: 3000, 3: 3000, 4: 2500}
    for dxl_id, goal in goals.items():
        group.addParam(dxl_id, list(to_le(goal, 4)))
    assert group.txPacket() == OK
    chain.sync()
    states = chain.states()
    assert {i: s.goal_position_ticks for i, s in states.items()} == goals
    assert states[2].goal_seq == states[3].goal_seq  # the pair, one packet
    chain.advance(10.0)
    reader = sdk.GroupSyncRead(port, ph, 132, 4)
    for dxl_id in P2_SERVOS:
        assert reader.addParam(dxl_id)
    assert ph.group(reader) == OK
    assert {i: reader.getData(i, 132, 4) for i in P2_SERVOS} == goals
    chain.set_temperature(2, 41.0)
    bulk = sdk.GroupBulkRead(port, ph)
    bulk.addParam(1, 132, 4)
    bulk.addParam(2, 146, 1)
    bulk.addParam(3, 144, 2)
    bulk.addParam(4, 0, 2)
    assert ph.group(bulk) == OK
    assert bulk.getData(1, 132, 4) == 1000 and bulk.getData(2, 146, 1) == 41
    assert bulk.getData(3, 144, 2) == 120 and bulk.getData(4, 0, 2) == 321


def test_p2_sync_read_with_a_missing_servo_times_out(bus2):
    chain, port, ph = bus2
    chain.inject(3, Fault.DISAPPEAR)
    reader = sdk.GroupSyncRead(port, ph, 132, 4)
    for dxl_id in P2_SERVOS:
        reader.addParam(dxl_id)
    assert reader.txRxPacket() == TIMEOUT
    assert reader.getData(1, 132, 4) == 0  # the SDK keeps nothing of a failed group read
    chain.clear_faults()
    assert ph.group(reader) == OK


def test_p2_overload_alert_and_reboot(bus2):
    chain, port, ph = bus2
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (OK, 0)
    chain.set_load(1, 9.0)  # above the 8.4 N m stall torque at 12 V
    value, comm, error = ph.read1ByteTxRx(port, 1, 70)
    assert comm == OK and error == P2_ALERT and value == HardwareErrorBit.OVERLOAD
    assert ok_p2(ph.read1ByteTxRx(port, 1, 64)) == 0  # shutdown cleared Torque Enable
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (OK, P2_ALERT | P2Error.RESULT_FAIL)  # only REBOOT helps
    chain.set_load(1, 0.0)
    assert ph.reboot(port, 1)[0] == OK
    assert ph.read1ByteTxRx(port, 1, 70) == (0, OK, 0)
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (OK, 0)


def ok_p2(result):
    value, comm, _ = result
    assert comm == OK
    return value


def test_p2_current_from_the_load_torque(bus2):
    chain, port, ph = bus2
    assert ph.write1ByteTxRx(port, 4, 64, 1) == (OK, 0)
    chain.set_load(4, -3.0)
    raw = ok(ph.read2ByteTxRx(port, 4, 126))
    expected = round(-3.0 / MX_106_2.torque_constant_nm_per_a / 0.00336)
    assert raw == expected & 0xFFFF
    assert MX_106_2.current_raw_to_a(expected) == pytest.approx(-3.0 / MX_106_2.torque_constant_nm_per_a, abs=0.002)


def test_p2_faults(bus2):
    chain, port, ph = bus2
    chain.inject(1, Fault.CORRUPT_CHECKSUM, count=1)
    assert ph.raw.read4ByteTxRx(port, 1, 132)[1] == CORRUPT
    chain.inject(1, Fault.DROP_REPLY, count=1)
    assert ph.raw.ping(port, 1)[1] == TIMEOUT
    chain.inject(1, Fault.ERROR_BIT, count=1, error_bits=P2_ALERT)
    assert ph.read4ByteTxRx(port, 1, 132) == (2048, OK, P2_ALERT)
    assert ok(ph.read4ByteTxRx(port, 1, 132)) == 2048


def test_p2_reg_write_and_broadcast_action(bus2):
    chain, port, ph = bus2
    for dxl_id in (2, 3):
        assert ph.regWriteTxRx(port, dxl_id, 116, 4, list(to_le(2500, 4))) == (OK, 0)
    assert ok(ph.read1ByteTxRx(port, 2, 69)) == 1
    assert ph.action(port, BROADCAST_ID) == OK
    chain.sync()
    assert chain.state(3).goal_position_ticks == 2500
    assert chain.state(2).goal_seq == chain.state(3).goal_seq


def test_p2_factory_reset_refused_and_clear(bus2):
    chain, port, ph = bus2
    assert ph.factoryReset(port, 1, 0x01) == (OK, P2Error.RESULT_FAIL)
    assert ok(ph.read1ByteTxRx(port, 1, 8)) == 3  # baud rate register still 1 Mbps
    assert ph.clearMultiTurn(port, 1) == (OK, 0)


def test_p2_byte_stuffing_end_to_end(bus2):
    chain, port, ph = bus2
    value = int.from_bytes(b"\xff\xff\xfd\x00", "little")  # FF FF FD on the wire
    assert ph.write4ByteTxRx(port, 1, 20, value) == (OK, 0)  # homing offset (EEPROM, torque off)
    assert chain.read_register(1, "homing_offset") == value
    # the reply carries FF FF FD FD (stuffed); the SDK unstuffs it
    assert ok(ph.read4ByteTxRx(port, 1, 20)) == value


def test_p2_broadcast_ping(bus2):
    chain, port, ph = bus2
    found, comm = ph.broadcastPing(port)  # the SDK listens for ~0.8 s
    assert comm == OK
    assert found == {i: [321, MX_106_2.firmware_version] for i in P2_SERVOS}


# ---------------------------------------------------------------------------------------------
# the chain object


def test_chain_config_errors():
    with pytest.raises(ChainConfigError, match="one protocol per chain"):
        ServoChain({1: "EX-106+", 2: "MX-106(2.0)"})
    with pytest.raises(ChainConfigError, match="duplicate servo IDs"):
        ServoChain([ServoSpec(1), ServoSpec(1)])
    with pytest.raises(ChainConfigError, match="no baud rate near 1234"):
        ServoChain({1: "EX-106+"}, baud_rate=1234)
    with pytest.raises(ChainConfigError, match="protocol 2.0 asked"):
        ServoChain({1: "EX-106+"}, protocol=2.0)
    with pytest.raises(ChainConfigError, match="^baud: not a chain setting"):
        ServoChain({1: "EX-106+"}, baud=57600)
    with pytest.raises(ChainConfigError, match="return_delay_us must be 0..508"):
        ServoChain({1: "EX-106+"}, return_delay_us=600)
    with pytest.raises(UnknownModelError, match="known models: EX-106\\+, RX-64"):
        ServoChain({1: "AX-12"})
    with pytest.raises(ChainStateError, match="not started"):
        ServoChain({1: "EX-106+"}).device_path
    assert get_model("ex106+") is EX_106_PLUS and get_model("mx-106(2.0)") is MX_106_2


def test_errors_cross_the_process_boundary(bus1):
    chain, port, ph = bus1
    with pytest.raises(UnknownServoError, match=r"no servo with ID 42 .* IDs: \[1, 2, 3, 4, 10, 11\]"):
        chain.state(42)
    with pytest.raises(ValueError, match="ERROR_BIT needs error_bits"):
        chain.inject(1, Fault.ERROR_BIT)
    with ServoChain({1: "EX-106+"}, isolation="thread") as wall:
        with pytest.raises(ChainStateError, match="manual_clock=True"):
            wall.advance(1.0)


def test_thread_isolation_and_initial_positions():
    specs = [ServoSpec(1, "RX-64", position_ticks=100), ServoSpec(2, "RX-64")]
    with ServoChain(specs, isolation="thread") as chain:
        port = open_port(chain)
        ph = Patient(sdk.PacketHandler(1.0), chain, port)
        assert ok(ph.read2ByteTxRx(port, 1, 36)) == 100 and ok(ph.read2ByteTxRx(port, 2, 36)) == 512
        assert ok(ph.read2ByteTxRx(port, 1, 30)) == 100  # goal = power-on position: no jump at torque on
        assert chain.state(1).position_rad == pytest.approx(RX_64.ticks_to_rad(100))
        port.closePort()


def test_bus_emulator_without_a_pty():
    """The protocol core is usable without the pty: bytes in, timed replies out."""
    cfg = ChainConfig(servos=(ServoSpec(1, "EX-106+"), ServoSpec(2, "EX-106+")), protocol=1,
                      return_delay_us=100, emulate_wire_time=True)
    bus = BusEmulator(cfg, clock=lambda: 0.0)
    ping = InstructionPacket(Protocol.V1, 1, Instruction.PING).encode()
    [(at, reply)] = bus.receive(ping, now=10.0)
    assert PacketStream(1, "status").feed(reply) == [StatusPacket(Protocol.V1, 1, 0)]
    assert at == pytest.approx(10.0 + (6 + 6) * 10e-6 + 100e-6)  # wire both ways + return delay
    # malformed SYNC_WRITE (5 bytes are not whole blocks of ID + 2): ignored, counted
    bad = InstructionPacket(Protocol.V1, BROADCAST_ID, Instruction.SYNC_WRITE,
                            bytes((30, 2, 1, 0, 8, 2, 0))).encode()
    assert bus.receive(bad, now=11.0) == []
    assert bus.stats().ignored == {"malformed SYNC_WRITE": 1}
    good = InstructionPacket(Protocol.V1, BROADCAST_ID, Instruction.SYNC_WRITE,
                             sync_write_params(1, 30, 2, {1: to_le(1000, 2), 2: to_le(1001, 2)})).encode()
    assert bus.receive(good, now=12.0) == []
    assert [s.get("goal_position") for s in bus.servos] == [1000, 1001]
    # a 2.0 chain refuses the broadcast Reset-All factory reset even when allowed (e-manual)
    cfg2 = ChainConfig(servos=(ServoSpec(1, "MX-106(2.0)"),), protocol=2, allow_factory_reset=True)
    bus2 = BusEmulator(cfg2, clock=lambda: 0.0)
    reset_all = InstructionPacket(Protocol.V2, BROADCAST_ID, Instruction.FACTORY_RESET, b"\xff").encode()
    assert bus2.receive(reset_all, now=0.0) == []
    assert bus2.servo(1).get("baud_rate") == 3
    write_id = InstructionPacket(Protocol.V2, 1, Instruction.WRITE, write_params(2, 7, b"\x07")).encode()
    [(_, reply)] = bus2.receive(write_id, now=0.0)
    assert bus2.servo(7).id == 7


def test_bus_timing_12_servos():
    """One 8 ms tick of the bridge: sync write 12 goals, read 12 present positions (report)."""
    ids = list(range(1, 13))
    timings = {}
    for wire in (False, True):
        with ServoChain({i: "EX-106+" for i in ids}, emulate_wire_time=wire) as chain:
            port = open_port(chain)
            ph = sdk.PacketHandler(1.0)
            group = sdk.GroupSyncWrite(port, ph, 30, 2)
            for i in ids:
                group.addParam(i, list(to_le(2048, 2)))
            cycles, stalled = [], 0
            for k in range(40):
                for i in ids:
                    group.changeParam(i, list(to_le(2048 + k, 2)))
                t0 = time.perf_counter()
                assert group.txPacket() == OK
                results = [ph.read2ByteTxRx(port, i, 36) for i in ids]
                if any(r[1] == TIMEOUT for r in results):  # a VM stall (see Patient): not bus time
                    stalled += 1
                    chain.sync()
                    port.clearPort()
                    continue
                assert all(r[1:] == (OK, 0) for r in results)
                cycles.append(time.perf_counter() - t0)
            assert stalled <= 10
            cycles.sort()
            timings[wire] = (cycles[len(cycles) // 2], cycles[int(len(cycles) * 0.9)])
            port.closePort()
    print(f"\nsync write + 12 reads, median / p90 [ms]: pty only {timings[False][0] * 1e3:.2f} / "
          f"{timings[False][1] * 1e3:.2f}; with 1 Mbps wire time {timings[True][0] * 1e3:.2f} / "
          f"{timings[True][1] * 1e3:.2f}")
    # wire time alone: sync write 4 + 12 x 3 = 40 bytes, 12 x (8 + 8) bytes of reads, 10 us each
    assert timings[True][0] >= (40 + 12 * 16) * 10e-6
    assert timings[False][0] < 0.05  # sanity only: a loaded host moves the figures 2x


def test_the_emulator_process_runs_at_real_time_priority_where_allowed(bus1):
    """A real servo answers whatever the host does: the emulator asks for SCHED_FIFO and says what it got."""
    chain, port, ph = bus1
    import os

    try:  # can this machine give a process SCHED_FIFO at all? (root without CAP_SYS_NICE cannot)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        allowed = True
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        allowed = False
    from gaitdeck.hardware.dynamixel.emulator.process import SERVO_RT_PRIORITY

    assert chain.scheduling == (f"SCHED_FIFO {SERVO_RT_PRIORITY}" if allowed else chain.scheduling)
    assert allowed or "SCHED_FIFO refused" in chain.scheduling
    with ServoChain({1: "EX-106+"}, isolation="thread") as local:
        assert local.scheduling.startswith("normal")  # in the caller's process: left alone


def test_a_ctrl_c_meant_for_the_controller_leaves_the_emulator_serving():
    """Ctrl-C signals the whole process group; the controller (the bridge) stands the robot
    through the chain after it, so the emulator process ignores SIGINT and stops when told."""
    import os
    import signal

    with ServoChain({1: "EX-106+"}) as chain:
        pid = chain.pid
        os.kill(pid, signal.SIGINT)
        deadline = time.monotonic() + 0.5
        while time.monotonic() < deadline:  # calls keep being answered, the process stays
            assert chain.state(1).id == 1
            time.sleep(0.05)
        assert chain.pid == pid and os.waitpid(pid, os.WNOHANG) == (0, 0)
    assert chain.pid is None
    with ServoChain({1: "EX-106+"}, isolation="thread") as local:
        assert local.pid is None

