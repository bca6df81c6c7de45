"""An emulated Dynamixel servo chain on a pseudo-terminal, for the unmodified dynamixel-sdk.

``ServoChain`` opens a pty pair; the controller side (the SDK's ``PortHandler``, the bridge)
opens the slave path (``/dev/pts/N``) like a USB2Dynamixel, and a server reads instruction
packets from the master side and answers status packets the way real servos do: PING, READ,
WRITE, REG_WRITE / ACTION, SYNC_WRITE, and in Protocol 2.0 SYNC_READ, BULK_READ, BULK_WRITE,
REBOOT, CLEAR. FACTORY_RESET is refused (an instruction error) unless the chain allows it.

Each servo has the control table of its model (``servo_models``) with the manual's access
rules: writing a read-only item is refused (1.0: Range Error bit, since Protocol 1.0 has no
access error; 2.0: Access Error), so is an EEPROM item while torque is on (2.0, the manual's
ROM lock) or while Lock (47) is set (1.0; once set, Lock stays 1 until power-off, a write of 0
included), a value out of the item's range (Range / Data Range Error) and a goal outside the
angle limits, even one past the position range (1.0: Angle Limit Error bit; 2.0: Data Limit
Error). A refused write changes nothing. A 1.0 broadcast PING gets no status packet (no 1.0
broadcast instruction does); a 2.0 broadcast ping is answered by every servo.

Motion: with torque on, the position moves toward Goal Position at the speed limit (Moving Speed
or Profile Velocity; 0 means the motor's no-load speed), capped by the DC-motor line
``w_no_load (1 - |tau| / tau_stall)`` at the present load torque, both scaled by supply voltage
over the datasheet's voltage. The state is advanced lazily to the clock's time whenever it is
read or changed, which is exact for this piecewise-constant motion. The load a servo carries is
set by the caller (``set_load``: the physics or the gait engine says what torque the servo
gives); current is ``load / k_t`` (``k_t`` = stall torque / stall current) in the model's units,
Present Load is ``load / stall torque`` in 1/1023. A load above the torque limit stalls the
servo and raises the overload error; temperature above Temperature Limit and voltage outside
the voltage limits raise their errors. Errors in Shutdown shut the servo down as the manual
says: 1.0 sets Torque Limit to 0, 2.0 clears Torque Enable and latches Hardware Error Status
(alert bit in every status) until REBOOT.

Line: the servos hear only the baud rate their Baud Rate register says (the chain sets it to
``baud_rate``; factory: 57600); the emulator reads the rate the controller set on the pty
(``tcgetattr`` on the master returns the slave's settings), so a port opened at the wrong rate
gets no answers, as on a real bus. A partial packet is dropped after ``inter_byte_timeout_s`` of
silence, so noise that looks like a header delays the next packet but does not swallow it.

Timing: replies wait for Return Delay Time (the chain sets it to ``return_delay_us``, 0 by
default, not the factory 500 us); with ``emulate_wire_time`` they are also held back by the time
the instruction and the reply would take on the wire at the line's baud rate, so the
controller sees real-bus round trips. Broadcast instructions get no reply: ``sync()`` waits
until the emulator has processed everything already written, before inspecting its state.

Faults per servo (``inject``): drop replies, corrupt their checksum / CRC, send them late or cut
short, put noise before them, add error bits, or disappear from the bus altogether.

Isolation: by default the emulator runs in a child process (``isolation="process"``, started
with ``python -m gaitdeck.hardware.servo_sim``; inspection calls are pickled over a socket). In
the same process its thread competes for the GIL with the SDK, whose receive loop polls the port
without sleeping; that adds about 0.5 ms median (p99 5 ms) to every transaction, which would
hide the real bus timing. ``isolation="thread"`` is simpler to debug.

Scheduling: a real servo answers after its Return Delay Time whatever the host does; this one
shares the host's CPUs. The emulator process therefore asks for SCHED_FIFO (``scheduling`` says
what it got), so its replies do not wait behind the host's other jobs. Two delays remain on a
loaded host: the kernel moves pty bytes through a work queue of normal priority (measured under 4
CPU hogs on 2 cores, load 25: 1 to 4 of 1500 reads waited past 10 ms), and a controller that is
itself descheduled reads the reply late. A controller tested against this chain must survive the
odd COMM_RX_TIMEOUT, as it must on a real bus.

Not emulated (stored, without effect): 1.0 wheel mode (both angle limits 0: the servo stays),
2.0 operating modes other than position control, Drive Mode (reverse, master/slave dual mode),
Homing Offset, indirect addresses, Bus Watchdog, Profile Acceleration, compliance slope / punch
(the servo tracks its goal exactly at the speed limit). FAST_SYNC_READ / FAST_BULK_READ are
answered as unknown instructions (not on the e-manual's Protocol 2.0 page used here); the
EX-106+ and RX servos ignore BULK_READ, which they do not have.

Run ``python -m gaitdeck.hardware.servo_sim --help`` for a standalone chain.
"""

from __future__ import annotations

import argparse
import enum
import errno
import heapq
import math
import os
import random
import select
import signal
import socket
import subprocess
import sys
import termios
import threading
import time
import tty
from collections import Counter, deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from multiprocessing.connection import Connection

from .dxl_protocol import (
    BROADCAST_ID, P2_ALERT, CorruptPacket, DynamixelError, HardwareErrorBit, Instruction, InstructionPacket,
    P1ErrorBit, P2Error, PacketStream, ParameterError, Protocol, StatusPacket, from_le, parse_bulk_read,
    parse_bulk_write, parse_read, parse_sync_read, parse_sync_write, parse_write, to_le,
)
from .servo_models import Area, Field, ServoModel, get_model

__all__ = [
    "ServoChain", "ServoSpec", "ChainConfig", "ServoState", "BusStats", "LoggedPacket", "Fault", "BusEmulator",
    "EmulatedServo", "ServoSimError", "UnknownServoError", "ChainStateError", "ChainConfigError", "main",
]


# ---------------------------------------------------------------------------------------------
# errors


class ServoSimError(DynamixelError):
    """Base of the emulated chain's errors."""


class UnknownServoError(ServoSimError, KeyError):
    def __init__(self, dxl_id: int, known: tuple[int, ...]):
        self.dxl_id = dxl_id
        self.known = known
        super().__init__(dxl_id, known)

    def __str__(self) -> str:
        return f"no servo with ID {self.dxl_id} on the emulated chain; IDs: {list(self.known)}"


class ChainStateError(ServoSimError, RuntimeError):
    """The chain is not running, or its emulator process stopped answering."""


class ChainConfigError(ServoSimError, ValueError):
    """An impossible chain: duplicate IDs, mixed protocols, a baud rate a model cannot do..."""


# ---------------------------------------------------------------------------------------------
# configuration and value objects


@dataclass(frozen=True)
class ServoSpec:
    """One servo of the chain. ``position_ticks``: power-on position (None: the center tick)."""

    id: int
    model: str = "EX-106+"
    position_ticks: int | None = None


@dataclass(frozen=True)
class ChainConfig:
    """Everything that builds a chain (picklable: it is sent to the emulator process)."""

    servos: tuple[ServoSpec, ...]
    protocol: int
    baud_rate: int = 1_000_000
    return_delay_us: int = 0
    emulate_wire_time: bool = False
    manual_clock: bool = False
    seed: int = 0
    temperature_c: float = 30.0
    voltage_v: float | None = None  # None: each model's datasheet voltage
    allow_factory_reset: bool = False
    inter_byte_timeout_s: float = 0.01


class Fault(str, enum.Enum):
    """What a servo can do wrong on the bus (see ``ServoChain.inject``)."""

    DROP_REPLY = "drop_reply"  # executes the instruction, its status packet is lost
    CORRUPT_CHECKSUM = "corrupt_checksum"  # status packet with a wrong checksum / CRC
    LATE_REPLY = "late_reply"  # status packet delayed by delay_s
    PARTIAL_REPLY = "partial_reply"  # only the first half of the status packet
    NOISE = "noise"  # garbage bytes on the line before the status packet
    ERROR_BIT = "error_bit"  # extra error bits in the status packet (nothing else changes)
    DISAPPEAR = "disappear"  # hears nothing, answers nothing (an unplugged servo)


@dataclass
class _FaultRule:
    fault: Fault
    remaining: int | None  # None: until cleared
    probability: float
    delay_s: float
    error_bits: int
    noise: bytes


@dataclass(frozen=True)
class ServoState:
    """A snapshot of one emulated servo, in SI units where it makes sense."""

    id: int
    model: str
    position_ticks: float  # true (unrounded) position
    goal_position_ticks: int
    position_rad: float  # from the model's center tick, + counter-clockwise
    goal_position_rad: float
    velocity_rad_s: float
    speed_limit_rad_s: float  # the commanded limit (math.inf: none), before the motor line
    torque_enabled: bool
    moving: bool
    load_nm: float  # torque the servo gives, as set by the caller
    current_a: float  # load / k_t while torque is on
    temperature_c: float
    voltage_v: float
    status_error: int  # the error byte a status packet would carry now
    hardware_error_status: int  # 2.0 only (latched shutdown causes); 0 on 1.0
    shut_down: bool  # 1.0: Torque Limit forced to 0; 2.0: latched hardware error
    goal_seq: int | None  # sequence number of the packet that last set the goal
    registered: bool  # a REG_WRITE waits for ACTION


@dataclass(frozen=True)
class LoggedPacket:
    time_s: float  # time.monotonic() when the packet was complete
    seq: int
    packet: InstructionPacket | None  # None for a corrupt packet
    raw: bytes = b""


@dataclass(frozen=True)
class BusStats:
    packets: dict[str, int]  # valid instruction packets by instruction name
    corrupt_packets: int
    discarded_bytes: int
    resyncs: int
    replies_queued: int
    replies_delivered: int
    replies_dropped: int  # by DROP_REPLY or a full line buffer
    faults_applied: dict[str, int]
    ignored: dict[str, int]  # instructions not acted on, by reason
    bytes_in: int
    bytes_out: int


class _ManualClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t

    def advance(self, dt_s: float) -> None:
        if not dt_s >= 0:
            raise ValueError(f"the clock only moves forward: dt_s = {dt_s}")
        self.t += dt_s


# ---------------------------------------------------------------------------------------------
# one servo


class EmulatedServo:
    """Control-table memory, access rules, motion and error state of one servo.

    Raw units at this edge (ticks, register values); ``now`` is the physics clock [s].
    """

    def __init__(self, model: ServoModel, spec: ServoSpec, cfg: ChainConfig, now: float):
        self.model = model
        self.protocol = model.protocol
        self.spec = spec
        self.cfg = cfg
        self.faults: list[_FaultRule] = []
        # register access is the hot path: decoded values are kept beside the memory bytes
        self._name = {key: model.field(key).name for key in [f.name for f in model.fields] + list(model.roles)}
        self._slots = {f.name: (f.address, f.end, f.signed, (1 << (8 * f.size)) - 1, f.size) for f in model.fields}
        self.vals: dict[str, int] = {}
        self.load_nm = 0.0
        self.temperature_c = cfg.temperature_c
        self.voltage_v = cfg.voltage_v if cfg.voltage_v is not None else model.spec_voltage_v
        self.pos = float(spec.position_ticks if spec.position_ticks is not None else model.center_tick)
        self.power_on(now)

    # -- power on, reboot, factory reset ------------------------------------------------------

    def power_on(self, now: float, *, keep_eeprom: bool = False, keep: tuple[str, ...] = ()) -> None:
        """Power-on state: manual initial values, then the chain's ID, baud and return delay."""
        old = bytes(getattr(self, "mem", b""))
        size = 256 if self.protocol is Protocol.V1 else self.model.table_end  # 1.0 addresses are one byte
        self.mem = self.model.initial_memory(size)
        self._decode(self.model.fields)
        if not old:
            self.put("id", self.spec.id)
            self.put("baud_rate", self.model.baud_register_for(self.cfg.baud_rate))
            self.put("return_delay_time", min(self.cfg.return_delay_us // 2, 254))
        else:
            for f in self.model.fields:
                if (keep_eeprom and f.area is Area.EEPROM) or f.name in keep:
                    self.mem[f.address:f.end] = old[f.address:f.end]
            self._decode(self.model.fields)
        self.put("firmware_version", self.model.firmware_version)
        if self.model.has("torque_limit"):
            self.put("torque_limit", self.get("max_torque"))  # Torque Limit starts at Max Torque (14)
        self.put("goal_position", round(self.pos))
        self.vel = 0.0  # [tick/s]
        self.state_bits = 0  # 1.0 error bits of present conditions
        self.hw_error = 0  # 2.0 latched Hardware Error Status
        self.registered_write: tuple[int, bytes] | None = None
        self.goal_seq: int | None = None
        self.last_t = now
        self._refresh(now)

    def reboot(self, now: float) -> None:
        """2.0 REBOOT: RAM back to initial values, EEPROM kept, hardware error cleared."""
        self.update(now)
        self.power_on(now, keep_eeprom=True)

    def factory_reset(self, now: float, option: int = 0xFF) -> None:
        """Manual initial values everywhere (2.0 option 0x01 keeps the ID, 0x02 ID and baud rate)."""
        self.update(now)
        keep = {0x01: ("id",), 0x02: ("id", "baud_rate")}.get(option, ())
        self.power_on(now, keep=keep)

    # -- raw memory ---------------------------------------------------------------------------

    @property
    def id(self) -> int:
        return self.vals["id"]

    def _decode(self, fields: Iterable[Field]) -> None:
        for f in fields:
            self.vals[f.name] = int.from_bytes(self.mem[f.address:f.end], "little", signed=f.signed)

    def get(self, name: str) -> int:
        """A control-table item by name or role, raw."""
        try:
            return self.vals[self._name[name]]
        except KeyError:
            self.model.field(name)  # raises UnknownFieldError naming the known fields
            raise

    def put(self, name: str, value: int) -> None:
        """Set an item, raw (no access rules)."""
        try:
            name = self._name[name]
        except KeyError:
            self.model.field(name)
            raise
        a, e, signed, mask, size = self._slots[name]
        raw = int(value) & mask
        self.mem[a:e] = raw.to_bytes(size, "little")
        self.vals[name] = raw - (mask + 1) if signed and raw > mask >> 1 else raw

    @property
    def baud_bps(self) -> int | None:
        return self.model.baud_of(self.get("baud_rate"))

    def hears(self, bps: int) -> bool:
        """True if this servo's Baud Rate matches the line (the manual's 3 % margin)."""
        mine = self.baud_bps
        return mine is not None and abs(mine - bps) <= 0.03 * bps

    @property
    def return_delay_s(self) -> float:
        return self.get("return_delay_time") * 2e-6  # unit 2 us

    def replies_to(self, instruction: int) -> bool:
        """Status Return Level: 0 only PING, 1 also READ, 2 everything."""
        level = self.get("status_return_level")
        if instruction == Instruction.PING:
            return True
        if instruction in (Instruction.READ, Instruction.SYNC_READ, Instruction.BULK_READ):
            return level >= 1
        return level >= 2

    # -- motion and conditions ----------------------------------------------------------------

    @property
    def torque_on(self) -> bool:
        return self.get("torque_enable") == 1

    def _torque_max_nm(self, stall_nm: float) -> float:
        """Torque the servo may give: Torque Limit (1.0) or Current Limit x k_t (2.0), at most stall."""
        if self.model.has("torque_limit"):
            return stall_nm * self.get("torque_limit") / 1023.0
        limit_a = self.get("current_limit") * self.model.current_unit_a
        return min(stall_nm, limit_a * self.model.torque_constant_nm_per_a)

    @property
    def _vscale(self) -> float:
        return self.voltage_v / self.model.spec_voltage_v

    def speed_limit_rad_s(self) -> float:
        """Commanded speed limit [rad/s]; math.inf when the register says 'no limit' (0)."""
        m = self.model
        if self.protocol is Protocol.V1:
            raw = self.get("moving_speed") & 0x3FF  # joint mode
            return math.inf if raw == 0 else m.speed_raw_to_rad_s(raw)
        raw = self.get("profile_velocity")
        limit = m.speed_raw_to_rad_s(self.get("velocity_limit"))
        return limit if raw == 0 else min(m.speed_raw_to_rad_s(raw), limit)

    def _position_limits(self) -> tuple[int, int]:
        return self.get("min_position"), self.get("max_position")

    def _wheel_mode(self) -> bool:
        return self.protocol is Protocol.V1 and self._position_limits() == (0, 0)

    def update(self, now: float) -> None:
        """Advance the motion and the error conditions to ``now`` [s] (registers: ``_refresh``)."""
        dt = max(0.0, now - self.last_t)
        self.last_t = now
        m = self.model
        stall = m.stall_torque_nm * self._vscale
        tau_max = self._torque_max_nm(stall)
        on = self.torque_on and not (self.protocol is Protocol.V2 and self.hw_error)
        overload = on and abs(self.load_nm) > tau_max
        speed = 0.0  # [tick/s] the servo can move at now
        if on and not overload and tau_max > 0 and not self._wheel_mode():
            # DC-motor line at this load, capped by the commanded speed (both [rad/s])
            free = m.no_load_speed_rad_s * self._vscale * max(0.0, 1.0 - abs(self.load_nm) / stall)
            speed = min(free, self.speed_limit_rad_s()) * m.ticks_per_rad
        goal = self.get("goal_position")
        err = goal - self.pos
        if dt > 0 and speed > 0 and err:
            step = speed * dt
            self.pos = float(goal) if abs(err) <= step else self.pos + math.copysign(step, err)
            err = goal - self.pos
        self.vel = math.copysign(speed, err) if speed > 0 and err else 0.0
        self._conditions(now, overload)

    def _conditions(self, now: float, overload: bool) -> None:
        temp_limit = self.get("temperature_limit")
        vmin, vmax = self.get("min_voltage_limit") / 10.0, self.get("max_voltage_limit") / 10.0
        overheating = self.temperature_c > temp_limit
        bad_voltage = not vmin <= self.voltage_v <= vmax
        shutdown = self.get("shutdown")
        if self.protocol is Protocol.V1:
            bits = ((P1ErrorBit.OVERLOAD if overload else 0) | (P1ErrorBit.OVERHEATING if overheating else 0)
                    | (P1ErrorBit.INPUT_VOLTAGE if bad_voltage else 0))
            self.state_bits = int(bits)
            if bits & shutdown and self.get("torque_limit"):
                self.put("torque_limit", 0)  # Alarm Shutdown: output 0 % through Torque Limit
            return
        bits = ((HardwareErrorBit.OVERLOAD if overload else 0) | (HardwareErrorBit.OVERHEATING if overheating else 0)
                | (HardwareErrorBit.INPUT_VOLTAGE if bad_voltage else 0))
        latched = int(bits) & shutdown
        if latched:
            self.hw_error |= latched
            self.put("torque_enable", 0)  # shutdown: Torque Enable cleared, REBOOT needed

    @property
    def shut_down(self) -> bool:
        if self.protocol is Protocol.V1:
            return bool(self.state_bits & self.get("shutdown"))
        return bool(self.hw_error)

    def current_a(self) -> float:
        return self.load_nm / self.model.torque_constant_nm_per_a if self.torque_on else 0.0

    def _refresh(self, now: float) -> None:
        """Write the present-state registers from the state."""
        m = self.model
        on = self.torque_on
        load = self.load_nm if on else 0.0
        speed_raw = round(abs(self.vel) / m.ticks_per_rad / (m.speed_unit_rpm * 2 * math.pi / 60))
        moving = 1 if on and round(self.pos) != self.get("goal_position") else 0
        stall = m.stall_torque_nm * self._vscale
        if self.protocol is Protocol.V1:
            self.put("present_position", min(max(round(self.pos), 0), m.position_max_tick))
            self.put("present_speed", min(speed_raw, 1023) | (0x400 if self.vel < 0 else 0))
            self.put("present_load", min(round(abs(load) / stall * 1023), 1023) | (0x400 if load < 0 else 0))
            self.put("present_voltage", min(round(self.voltage_v * 10), 255))
            self.put("present_temperature", min(max(round(self.temperature_c), 0), 255))
            self.put("registered", 1 if self.registered_write else 0)
            self.put("moving", moving)
            if m.has("present_current"):
                self.put("present_current", m.current_a_to_raw(self.current_a()))
            return
        self.put("present_position", round(self.pos))
        self.put("present_velocity", round(math.copysign(speed_raw, self.vel)) if self.vel else 0)
        self.put("present_current", m.current_a_to_raw(self.current_a()))
        self.put("present_input_voltage", round(self.voltage_v * 10))
        self.put("present_temperature", min(max(round(self.temperature_c), 0), 255))
        self.put("moving", moving)
        self.put("moving_status", 0 if moving else 1)  # bit 0: in position
        self.put("realtime_tick", int(now * 1000) % 32768)
        self.put("position_trajectory", round(self.pos))
        self.put("velocity_trajectory", self.get("present_velocity"))
        self.put("registered_instruction", 1 if self.registered_write else 0)
        self.put("hardware_error_status", self.hw_error)

    # -- the bus side --------------------------------------------------------------------------

    def status_error(self, instruction_error: int = 0) -> int:
        """The status error byte: 1.0 condition bits | this instruction's bits; 2.0 alert + number."""
        if self.protocol is Protocol.V1:
            return (instruction_error | self.state_bits) & 0x7F
        return instruction_error | (P2_ALERT if self.hw_error else 0)

    def read(self, address: int, length: int, now: float) -> tuple[int, bytes]:
        """(instruction error, data). Gaps in the table read as 0."""
        self.update(now)
        self._refresh(now)
        end = address + length
        if self.protocol is Protocol.V1:
            if length == 0 or end > len(self.mem):
                return int(P1ErrorBit.RANGE), bytes(length)  # zeros: the SDK indexes the data it asked for
            return 0, bytes(self.mem[address:end])
        if length == 0 or end > len(self.mem):
            return int(P2Error.ACCESS), b""
        return 0, bytes(self.mem[address:end])

    def write(self, address: int, data: bytes, now: float, seq: int | None = None, *, dry_run: bool = False) -> int:
        """Apply a WRITE with the manual's rules; return the instruction error (0: written).

        A refused write changes nothing.
        """
        self.update(now)
        err, touched = self._check_write(address, data)
        if err or dry_run:
            return err
        locked = self.protocol is Protocol.V1 and self.get("lock") == 1
        self.mem[address:address + len(data)] = data
        self._decode(touched)
        if locked:
            self.put("lock", 1)  # EX-106+ e-manual, Lock (47): once 1, it is 0 again only after power-off
        goal = self.model.field("goal_position")
        if address < goal.end and address + len(data) > goal.address:
            self.goal_seq = seq
        self.update(now)  # the new goal / limits take effect now
        return 0

    def _check_write(self, address: int, data: bytes) -> tuple[int, list[Field]]:
        m, v1 = self.model, self.protocol is Protocol.V1
        end = address + len(data)
        range_err = int(P1ErrorBit.RANGE) if v1 else int(P2Error.DATA_RANGE)
        if not data or end > len(self.mem):
            return range_err if v1 else int(P2Error.ACCESS), []
        touched: list[Field] = []
        for a in range(address, end):
            f = m.field_at(a)
            if f is None:
                if not v1:
                    return int(P2Error.ACCESS), []  # 2.0: an address that has not been defined
                continue
            if not touched or touched[-1] is not f:
                touched.append(f)
        for f in touched:
            if not v1 and (f.address < address or f.end > end):
                return int(P2Error.DATA_LENGTH), []  # shorter than the item
            if not f.writable:
                return int(P1ErrorBit.RANGE) if v1 else int(P2Error.ACCESS), []
            if f.area is Area.EEPROM:
                if not v1 and self.torque_on:
                    return int(P2Error.ACCESS), []  # EEPROM locked while torque is on
                if v1 and self.get("lock"):
                    return int(P1ErrorBit.RANGE), []  # Lock (47) = 1: EEPROM cannot be modified
        new = bytearray(self.mem)
        new[address:end] = data
        for f in touched:
            value = from_le(new[f.address:f.end], f.signed)
            # a goal outside CW..CCW Angle Limit (even past the position range, e.g. 4096) is the
            # Angle Limit error (Protocol 1.0 status Error bit 1, EX-106+ Goal Position (30))
            if f.name == "goal_position" and not self._wheel_mode() and (v1 or self.get("operating_mode") == 3):
                lo, hi = self._position_limits()
                if not lo <= value <= hi:
                    return int(P1ErrorBit.ANGLE_LIMIT) if v1 else int(P2Error.DATA_LIMIT), []
            if f.lo is not None and not f.lo <= value <= f.hi:
                return range_err, []
            if f.name == "torque_enable" and value == 1 and not v1 and self.hw_error:
                return int(P2Error.RESULT_FAIL), []  # after a shutdown only REBOOT restores torque
        return 0, touched

    # -- inspection ----------------------------------------------------------------------------

    def snapshot(self, now: float) -> ServoState:
        self.update(now)
        self._refresh(now)
        m = self.model
        return ServoState(
            id=self.id, model=m.name, position_ticks=self.pos, goal_position_ticks=self.get("goal_position"),
            position_rad=m.ticks_to_rad(self.pos), goal_position_rad=m.ticks_to_rad(self.get("goal_position")),
            velocity_rad_s=self.vel / m.ticks_per_rad, speed_limit_rad_s=self.speed_limit_rad_s(),
            torque_enabled=self.torque_on, moving=bool(self.get("moving")), load_nm=self.load_nm,
            current_a=self.current_a(), temperature_c=self.temperature_c, voltage_v=self.voltage_v,
            status_error=self.status_error(), hardware_error_status=self.hw_error, shut_down=self.shut_down,
            goal_seq=self.goal_seq, registered=self.registered_write is not None,
        )


# ---------------------------------------------------------------------------------------------
# the bus


class BusEmulator:
    """Turns received bytes into status packets to send, with their delivery times. No I/O.

    ``receive(data, now_s)`` returns ``[(deliver_at_s, bytes)]`` on the ``time.monotonic()``
    scale; the physics uses ``clock`` (wall or manual). Not thread-safe: hold ``lock``.
    """

    def __init__(self, cfg: ChainConfig, clock=time.monotonic):
        self.cfg = cfg
        self.protocol = Protocol.of(cfg.protocol)
        self.clock = clock
        self.lock = threading.RLock()
        self._handler_map = self._handlers()
        self.reset()

    def reset(self) -> None:
        now = self.clock()
        self.line_baud = self.cfg.baud_rate  # what the controller set on the pty (the server updates it)
        self.rng = random.Random(self.cfg.seed)  # fault probabilities repeat after a reset
        self.servos = [EmulatedServo(get_model(s.model), s, self.cfg, now) for s in self.cfg.servos]
        self.stream = PacketStream(self.protocol, "instruction")
        self.seq = 0
        self.log: deque[LoggedPacket] = deque(maxlen=4096)
        self.packets: Counter[str] = Counter()
        self.ignored: Counter[str] = Counter()
        self.faults_applied: Counter[str] = Counter()
        self.resyncs = self.replies_queued = self.replies_delivered = self.replies_dropped = 0
        self.bytes_in = self.bytes_out = 0

    # -- lookup --------------------------------------------------------------------------------

    def servo(self, dxl_id: int) -> EmulatedServo:
        for s in self.servos:
            if s.id == dxl_id:
                return s
        raise UnknownServoError(dxl_id, tuple(s.id for s in self.servos))

    def _present(self, s: EmulatedServo) -> bool:
        """On the bus: hears the line's baud rate and has not disappeared (consumes DISAPPEAR)."""
        if not s.hears(self.line_baud):
            return False
        for rule in s.faults:
            if rule.fault is Fault.DISAPPEAR and self._fires(rule):
                self._consume(s, rule)
                return False
        return True

    def _targets(self, dxl_id: int) -> list[EmulatedServo]:
        if dxl_id == BROADCAST_ID:
            return sorted((s for s in self.servos if self._present(s)), key=lambda s: s.id)
        return [s for s in self.servos if s.id == dxl_id and self._present(s)]

    # -- input ---------------------------------------------------------------------------------

    def receive(self, data: bytes, now: float) -> list[tuple[float, bytes]]:
        self.bytes_in += len(data)
        out: list[tuple[float, bytes]] = []
        for item in self.stream.feed(data):
            out += self._handle(item, now)
        return out

    def resync(self, now: float) -> list[tuple[float, bytes]]:
        """The line went quiet with a partial packet buffered: drop it byte by byte (inter-byte timeout)."""
        out: list[tuple[float, bytes]] = []
        while self.stream.pending:
            self.resyncs += 1
            for item in self.stream.resync():
                out += self._handle(item, now)
        return out

    def _handle(self, item, now: float) -> list[tuple[float, bytes]]:
        self.seq += 1
        if isinstance(item, CorruptPacket):
            self.log.append(LoggedPacket(now, self.seq, None, item.raw))
            if item.id is None or item.id == BROADCAST_ID:
                return []
            # the addressed servo reports the checksum / CRC error
            replies = []
            for s in self._targets(item.id):
                if s.get("status_return_level") >= 2:
                    e = int(P1ErrorBit.CHECKSUM) if self.protocol is Protocol.V1 else int(P2Error.CRC)
                    replies.append((s, StatusPacket(self.protocol, s.id, s.status_error(e))))
            return self._schedule(replies, len(item.raw), now)
        pkt: InstructionPacket = item
        self.log.append(LoggedPacket(now, self.seq, pkt))
        self.packets[pkt.name] += 1
        handler = self._handler_map.get(pkt.instruction)
        if handler is None:
            return self._unsupported(pkt, now, "unknown instruction")
        try:
            replies = handler(pkt, self.clock())
        except ParameterError:
            self.ignored[f"malformed {pkt.name}"] += 1
            if pkt.is_broadcast:
                return []
            code = int(P1ErrorBit.INSTRUCTION) if self.protocol is Protocol.V1 else int(P2Error.INSTRUCTION)
            replies = [self._status(s, code) for s in self._targets(pkt.id) if s.replies_to(Instruction.WRITE)]
        return self._schedule(replies, self._wire_len(pkt), now)

    def _wire_len(self, pkt: InstructionPacket) -> int:
        """Bytes of the instruction on the wire (byte stuffing, rare, is not counted)."""
        return len(pkt.params) + (6 if self.protocol is Protocol.V1 else 10)

    def _handlers(self):
        common = {
            Instruction.PING: self._ping, Instruction.READ: self._read, Instruction.WRITE: self._write,
            Instruction.REG_WRITE: self._reg_write, Instruction.ACTION: self._action,
            Instruction.FACTORY_RESET: self._factory_reset, Instruction.SYNC_WRITE: self._sync_write,
            Instruction.BULK_READ: self._bulk_read,
        }
        if self.protocol is Protocol.V2:
            common.update({
                Instruction.REBOOT: self._reboot, Instruction.CLEAR: self._clear,
                Instruction.SYNC_READ: self._sync_read, Instruction.BULK_WRITE: self._bulk_write,
                Instruction.STATUS: self._status_seen,
            })
        return common

    def _status(self, s: EmulatedServo, error: int = 0, params: bytes = b"", dxl_id: int | None = None):
        return s, StatusPacket(self.protocol, s.id if dxl_id is None else dxl_id, s.status_error(error), params)

    def _unsupported(self, pkt: InstructionPacket, now: float, reason: str):
        self.ignored[f"{reason} {pkt.name}"] += 1
        if pkt.is_broadcast:
            return []
        code = int(P1ErrorBit.INSTRUCTION) if self.protocol is Protocol.V1 else int(P2Error.INSTRUCTION)
        replies = [self._status(s, code) for s in self._targets(pkt.id) if s.replies_to(Instruction.WRITE)]
        return self._schedule(replies, self._wire_len(pkt), now)

    # -- instructions (each returns [(servo, StatusPacket)] in the order they answer) ------------

    def _ping(self, pkt, t):
        if pkt.is_broadcast and self.protocol is Protocol.V1:
            return []  # 1.0: no Status Packet to the broadcast ID, PING included (e-manual, Status Return Level)
        replies = []  # 2.0 broadcast ping: every servo answers, in ID order
        for s in self._targets(pkt.id):
            s.update(t)
            params = b"" if self.protocol is Protocol.V1 else to_le(s.model.model_number, 2) + bytes(
                (s.model.firmware_version,))
            replies.append(self._status(s, 0, params))
        return replies

    def _read(self, pkt, t):
        if pkt.is_broadcast:
            self.ignored["broadcast READ"] += 1
            return []
        address, length = parse_read(self.protocol, pkt.params)
        replies = []
        for s in self._targets(pkt.id):
            err, data = s.read(address, length, t)
            if s.replies_to(pkt.instruction):
                replies.append(self._status(s, err, data))
        return replies

    def _write(self, pkt, t):
        address, data = parse_write(self.protocol, pkt.params)
        replies = []
        for s in self._targets(pkt.id):
            old_id = s.id
            err = s.write(address, data, t, self.seq)
            if not pkt.is_broadcast and s.replies_to(pkt.instruction):
                replies.append(self._status(s, err, dxl_id=old_id))  # a new ID answers under the old one
        return replies

    def _reg_write(self, pkt, t):
        address, data = parse_write(self.protocol, pkt.params, "REG_WRITE")
        replies = []
        for s in self._targets(pkt.id):
            err = s.write(address, data, t, dry_run=True)
            if not err:
                s.registered_write = (address, data)
                s.update(t)
            if not pkt.is_broadcast and s.replies_to(pkt.instruction):
                replies.append(self._status(s, err))
        return replies

    def _action(self, pkt, t):
        replies = []
        for s in self._targets(pkt.id):
            err = 0
            if s.registered_write is None:
                err = int(P1ErrorBit.INSTRUCTION) if self.protocol is Protocol.V1 else int(P2Error.INSTRUCTION)
            else:
                address, data = s.registered_write
                s.registered_write = None
                s.write(address, data, t, self.seq)
            if not pkt.is_broadcast and s.replies_to(pkt.instruction):
                replies.append(self._status(s, err))
        return replies

    def _factory_reset(self, pkt, t):
        option = pkt.params[0] if pkt.params else 0xFF
        targets = self._targets(pkt.id)
        if not self.cfg.allow_factory_reset or (pkt.is_broadcast and option == 0xFF and
                                                self.protocol is Protocol.V2):
            self.ignored["FACTORY_RESET refused"] += 1
            code = int(P1ErrorBit.INSTRUCTION) if self.protocol is Protocol.V1 else int(P2Error.RESULT_FAIL)
            return [self._status(s, code) for s in targets if not pkt.is_broadcast and s.replies_to(pkt.instruction)]
        replies = [self._status(s) for s in targets if not pkt.is_broadcast and s.replies_to(pkt.instruction)]
        for s in targets:
            s.factory_reset(t, option if self.protocol is Protocol.V2 else 0xFF)
        return replies

    def _reboot(self, pkt, t):
        targets = self._targets(pkt.id)
        replies = [self._status(s) for s in targets if not pkt.is_broadcast and s.replies_to(pkt.instruction)]
        for s in targets:
            s.reboot(t)
        return replies

    def _clear(self, pkt, t):
        replies = []
        for s in self._targets(pkt.id):
            s.update(t)
            err = int(P2Error.RESULT_FAIL) if s.get("moving") else 0  # only when stopped (e-manual)
            if not pkt.is_broadcast and s.replies_to(pkt.instruction):
                replies.append(self._status(s, err))
        return replies

    def _sync_write(self, pkt, t):
        if not pkt.is_broadcast:
            self.ignored["SYNC_WRITE not broadcast"] += 1
            return []
        address, _, blocks = parse_sync_write(self.protocol, pkt.params)
        present = {s.id: s for s in self._targets(BROADCAST_ID)}
        for dxl_id, data in blocks.items():
            if dxl_id in present:
                present[dxl_id].write(address, data, t, self.seq)
        return []

    def _sync_read(self, pkt, t):
        address, length, ids = parse_sync_read(pkt.params)
        present = {s.id: s for s in self._targets(BROADCAST_ID)}
        replies = []
        for dxl_id in dict.fromkeys(ids):
            s = present.get(dxl_id)
            if s is not None:
                err, data = s.read(address, length, t)
                if s.replies_to(pkt.instruction):
                    replies.append(self._status(s, err, data))
        return replies

    def _bulk_read(self, pkt, t):
        present = {s.id: s for s in self._targets(BROADCAST_ID)}
        if self.protocol is Protocol.V1 and not any(s.model.supports_bulk_read for s in present.values()):
            self.ignored["BULK_READ not supported by these models"] += 1
            return []
        replies, seen = [], set()
        for dxl_id, address, length in parse_bulk_read(self.protocol, pkt.params):
            s = present.get(dxl_id)
            if s is None or dxl_id in seen or not s.model.supports_bulk_read:
                continue
            seen.add(dxl_id)  # the same ID twice: only the first is processed
            err, data = s.read(address, length, t)
            if s.replies_to(pkt.instruction):
                replies.append(self._status(s, err, data))
        return replies

    def _bulk_write(self, pkt, t):
        present = {s.id: s for s in self._targets(BROADCAST_ID)}
        for dxl_id, address, data in parse_bulk_write(pkt.params):
            if dxl_id in present:
                present[dxl_id].write(address, data, t, self.seq)
        return []

    def _status_seen(self, pkt, t):
        return []  # another device's status packet on the line: servos ignore it

    # -- output: timing and faults -------------------------------------------------------------

    def _wire_s(self, nbytes: int) -> float:
        return nbytes * 10.0 / self.line_baud if self.cfg.emulate_wire_time else 0.0

    def _schedule(self, replies, instruction_len: int, now: float) -> list[tuple[float, bytes]]:
        """Delivery times: each servo waits its return delay after the instruction (and the
        preceding reply, as in SYNC_READ / BULK_READ); on the wire the bytes take their time."""
        out = []
        line_free = now + self._wire_s(instruction_len)
        for s, status in replies:
            start = max(line_free, now + self._wire_s(instruction_len) + s.return_delay_s)
            data = status.encode()
            done = start + self._wire_s(len(data))
            line_free = done
            self.replies_queued += 1
            sent = self._apply_faults(s, status, data, done)
            if sent is not None:
                out.append(sent)
        return out

    def _fires(self, rule: _FaultRule) -> bool:
        return rule.probability >= 1.0 or self.rng.random() < rule.probability

    def _consume(self, s: EmulatedServo, rule: _FaultRule) -> None:
        self.faults_applied[rule.fault.value] += 1
        if rule.remaining is not None:
            rule.remaining -= 1
            if rule.remaining <= 0:
                s.faults.remove(rule)

    def _apply_faults(self, s: EmulatedServo, status: StatusPacket, data: bytes, at: float):
        rules = [r for r in s.faults if r.fault is not Fault.DISAPPEAR]
        firing = [r for r in rules if self._fires(r)]
        for r in list(firing):
            self._consume(s, r)
        kinds = {r.fault for r in firing}
        for r in firing:
            if r.fault is Fault.ERROR_BIT:
                bits = r.error_bits & (0x7F if self.protocol is Protocol.V1 else 0xFF)
                data = StatusPacket(status.protocol, status.id, status.error | bits, status.params).encode()
        if Fault.DROP_REPLY in kinds:
            self.replies_dropped += 1
            return None
        if Fault.CORRUPT_CHECKSUM in kinds:
            data = data[:-1] + bytes(((data[-1] ^ 0x5A) or 0x01,))
        if Fault.PARTIAL_REPLY in kinds:
            data = data[:max(1, len(data) // 2)]
        for r in firing:
            if r.fault is Fault.NOISE:
                data = r.noise + data
            if r.fault is Fault.LATE_REPLY:
                at += r.delay_s
        return at, data

    # -- control (called by ServoChain, under ``lock``) -----------------------------------------

    def inject(self, dxl_id: int, fault: Fault | str, *, count: int | None = None, probability: float = 1.0,
               delay_s: float = 0.1, error_bits: int = 0, noise: bytes = b"\x00\x55\xaa\xff\x13") -> None:
        fault = Fault(fault)
        if count is not None and count < 1:
            raise ValueError(f"count must be >= 1 or None (until cleared), not {count}")
        if not 0.0 < probability <= 1.0:
            raise ValueError(f"probability must be in (0, 1], not {probability}")
        if fault is Fault.ERROR_BIT and not error_bits:
            raise ValueError("Fault.ERROR_BIT needs error_bits (e.g. P1ErrorBit.OVERLOAD)")
        self.servo(dxl_id).faults.append(_FaultRule(fault, count, probability, float(delay_s), int(error_bits),
                                                    bytes(noise)))

    def clear_faults(self, dxl_id: int | None = None) -> None:
        for s in self.servos if dxl_id is None else [self.servo(dxl_id)]:
            s.faults.clear()

    def stats(self) -> BusStats:
        return BusStats(
            packets=dict(self.packets), corrupt_packets=self.stream.corrupt, discarded_bytes=self.stream.discarded,
            resyncs=self.resyncs, replies_queued=self.replies_queued, replies_delivered=self.replies_delivered,
            replies_dropped=self.replies_dropped, faults_applied=dict(self.faults_applied), ignored=dict(self.ignored),
            bytes_in=self.bytes_in, bytes_out=self.bytes_out,
        )


# ---------------------------------------------------------------------------------------------
# the pty server


_TERMIOS_BAUD = {getattr(termios, f"B{b}"): b for b in (
    9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000, 1152000, 1500000, 2000000,
    2500000, 3000000, 3500000, 4000000) if hasattr(termios, f"B{b}")}


class _LineServer:
    """Owns the pty pair; a thread reads instructions, feeds the bus, writes replies on time."""

    def __init__(self, bus: BusEmulator):
        self.bus = bus
        self.master, self.slave = os.openpty()
        tty.setraw(self.master)
        tty.setraw(self.slave)  # raw on both sides: no echo, no CR/LF translation
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)
        self._wake_r, self._wake_w = os.pipe()
        self._stop = threading.Event()
        self._barriers: list[threading.Event] = []
        self._barrier_lock = threading.Lock()
        self._pending: list[tuple[float, int, bytes]] = []
        self._n = 0
        self._thread = threading.Thread(target=self._run, name=f"servo-chain {self.path}", daemon=True)
        self.error: BaseException | None = None

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        try:
            os.write(self._wake_w, b"x")
        except OSError:
            pass
        self._thread.join(timeout=2.0)
        for fd in (self.master, self.slave, self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass

    def drain(self, timeout_s: float) -> bool:
        """Wait until every byte the controller wrote before this call has been processed."""
        done = threading.Event()
        with self._barrier_lock:
            self._barriers.append(done)
        os.write(self._wake_w, b"d")
        return done.wait(timeout_s)

    def _push(self, outs: list[tuple[float, bytes]]) -> None:
        for at, data in outs:
            self._n += 1
            heapq.heappush(self._pending, (at, self._n, data))

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as e:  # keep the reason for ServoChain to report
            self.error = e

    def _loop(self) -> None:
        bus, ibt = self.bus, self.bus.cfg.inter_byte_timeout_s
        last_rx = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            timeout = 0.05
            if self._pending:
                timeout = min(timeout, self._pending[0][0] - now)
            if bus.stream.pending:
                timeout = min(timeout, last_rx + ibt - now)
            ready, _, _ = select.select([self.master, self._wake_r], [], [], max(0.0, timeout))
            now = time.monotonic()
            with self._barrier_lock:
                barriers, self._barriers = self._barriers, []
            got = False
            if self.master in ready or barriers:
                while True:  # drain what is there (all of it when a barrier waits)
                    data = self._read()
                    if not data:
                        break
                    got = True
                    last_rx = now
                    baud = self._line_baud()
                    with bus.lock:
                        if baud:
                            bus.line_baud = baud
                        self._push(bus.receive(data, now))
                    if not barriers:
                        break
            if not got and bus.stream.pending and now - last_rx >= ibt:
                with bus.lock:
                    self._push(bus.resync(now))
            if self._wake_r in ready:
                os.read(self._wake_r, 64)
            self._deliver(time.monotonic())
            for done in barriers:  # after delivery: replies due now are on the line when sync() returns
                done.set()

    def _read(self) -> bytes:
        try:
            return os.read(self.master, 65536)
        except BlockingIOError:
            return b""
        except OSError as e:  # EIO: nobody has the slave open (we keep one fd, so rare)
            if e.errno != errno.EIO:
                raise
            time.sleep(0.001)
            return b""

    def _line_baud(self) -> int | None:
        """The bit rate the controller set on the slave (tcgetattr on the master reads the slave's
        settings). None for a custom rate (BOTHER): the chain's baud rate is assumed then."""
        try:
            return _TERMIOS_BAUD.get(termios.tcgetattr(self.master)[5])
        except termios.error:
            return None

    def _deliver(self, now: float) -> None:
        while self._pending and self._pending[0][0] <= now:
            _, _, data = heapq.heappop(self._pending)
            try:
                n = os.write(self.master, data)
            except BlockingIOError:
                n = 0
            with self.bus.lock:
                if n == len(data):
                    self.bus.replies_delivered += 1
                    self.bus.bytes_out += n
                else:  # the controller does not read: the line buffer is full
                    self.bus.replies_dropped += 1
                    self.bus.bytes_out += n


# ---------------------------------------------------------------------------------------------
# the control surface, shared by the thread and the process modes


class _Controller:
    """The chain in this process: bus + pty server + the inspection / injection calls."""

    METHODS = frozenset({
        "device_path", "state", "states", "read_register", "write_register", "set_load", "set_loads",
        "set_temperature", "set_voltage", "set_present_position", "advance", "inject", "clear_faults", "stats",
        "packet_log", "reset", "ids", "sync", "get_scheduling",
    })

    def __init__(self, cfg: ChainConfig):
        self.cfg = cfg
        self.scheduling = "normal (in the caller's process)"
        self.clock = _ManualClock() if cfg.manual_clock else time.monotonic
        self.bus = BusEmulator(cfg, self.clock)
        self.server = _LineServer(self.bus)

    def start(self) -> None:
        self.server.start()

    def stop(self) -> None:
        self.server.stop()

    def _check(self) -> None:
        if self.server.error is not None:
            raise ChainStateError(f"the emulator's server thread stopped: {self.server.error!r}")

    def device_path(self) -> str:
        return self.server.path

    def get_scheduling(self) -> str:
        return self.scheduling

    def sync(self, timeout_s: float = 2.0) -> None:
        self._check()
        if not self.server.drain(timeout_s):
            raise ChainStateError(f"the emulator did not catch up with the line within {timeout_s} s")

    def ids(self) -> list[int]:
        with self.bus.lock:
            return [s.id for s in self.bus.servos]

    def state(self, dxl_id: int) -> ServoState:
        self._check()
        with self.bus.lock:
            return self.bus.servo(dxl_id).snapshot(self.clock())

    def states(self) -> dict[int, ServoState]:
        self._check()
        with self.bus.lock:
            now = self.clock()
            return {s.id: s.snapshot(now) for s in self.bus.servos}

    def read_register(self, dxl_id: int, name: str) -> int:
        with self.bus.lock:
            s = self.bus.servo(dxl_id)
            now = self.clock()
            s.update(now)
            s._refresh(now)
            return s.get(name)

    def write_register(self, dxl_id: int, name: str, value: int) -> None:
        """Backdoor write: no access rules (test setup, e.g. a Lock or a Shutdown value)."""
        with self.bus.lock:
            s = self.bus.servo(dxl_id)
            now = self.clock()
            s.update(now)
            s.put(name, value)
            s.update(now)

    def set_load(self, dxl_id: int, torque_nm: float) -> None:
        self.set_loads({dxl_id: torque_nm})

    def set_loads(self, torques_nm: Mapping[int, float]) -> None:
        with self.bus.lock:
            now = self.clock()
            for dxl_id, tau in torques_nm.items():
                if not math.isfinite(tau):
                    raise ValueError(f"load torque of servo {dxl_id} must be finite, not {tau}")
                s = self.bus.servo(dxl_id)
                s.update(now)
                s.load_nm = float(tau)
                s.update(now)

    def set_temperature(self, dxl_id: int, temperature_c: float) -> None:
        with self.bus.lock:
            s = self.bus.servo(dxl_id)
            now = self.clock()
            s.update(now)
            s.temperature_c = float(temperature_c)
            s.update(now)

    def set_voltage(self, voltage_v: float, dxl_id: int | None = None) -> None:
        with self.bus.lock:
            now = self.clock()
            for s in self.bus.servos if dxl_id is None else [self.bus.servo(dxl_id)]:
                s.update(now)
                s.voltage_v = float(voltage_v)
                s.update(now)

    def set_present_position(self, dxl_id: int, ticks: float) -> None:
        """Move the horn from outside (by hand, or the physics with torque off)."""
        with self.bus.lock:
            s = self.bus.servo(dxl_id)
            now = self.clock()
            s.update(now)
            s.pos = float(ticks)
            s.update(now)

    def advance(self, dt_s: float) -> None:
        if not isinstance(self.clock, _ManualClock):
            raise ChainStateError("advance() needs a chain built with manual_clock=True")
        with self.bus.lock:
            self.clock.advance(dt_s)

    def inject(self, dxl_id: int, fault, **kw) -> None:
        with self.bus.lock:
            self.bus.inject(dxl_id, fault, **kw)

    def clear_faults(self, dxl_id: int | None = None) -> None:
        with self.bus.lock:
            self.bus.clear_faults(dxl_id)

    def stats(self) -> BusStats:
        with self.bus.lock:
            return self.bus.stats()

    def packet_log(self, last: int | None = None) -> list[LoggedPacket]:
        with self.bus.lock:
            log = list(self.bus.log)
        return log[-last:] if last else log

    def reset(self) -> None:
        """Power-cycle every servo (config state), clear faults, loads, stats and the log."""
        with self.bus.lock:
            self.bus.reset()


#: real-time priority of the emulator process (SCHED_FIFO, 1..99): above every normal job, low
#: among real-time ones
SERVO_RT_PRIORITY = 10


def _servo_scheduling() -> str:
    """Put the calling thread (and the threads it starts) on SCHED_FIFO; say what it got.

    A real servo answers after its Return Delay Time whatever the host does; an emulated one
    shares the host's CPUs, and at normal priority its reply waits behind every runnable job
    (measured under 4 CPU hogs on 2 cores: 207 of 1500 reads waited past a 10 ms timeout at
    normal priority, 4 with SCHED_FIFO). Without the privilege it stays at normal priority.
    """
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(SERVO_RT_PRIORITY))
    except (AttributeError, OSError) as e:
        return f"normal (SCHED_FIFO refused: {getattr(e, 'strerror', None) or e})"
    return f"SCHED_FIFO {SERVO_RT_PRIORITY}"


def _child_main(fd: int) -> None:
    """Entry of the emulator process: serve the chain, answer control calls until told to stop."""
    conn = Connection(fd)
    cfg: ChainConfig = conn.recv()
    scheduling = _servo_scheduling()  # before the server thread starts: it inherits the policy
    try:
        ctl = _Controller(cfg)
        ctl.scheduling = scheduling
        ctl.start()
    except BaseException as e:  # report a bad config to the parent instead of dying silently
        conn.send(("err", e))
        return
    conn.send(("ok", ctl.device_path()))
    try:
        while True:
            try:
                method, args, kwargs = conn.recv()
            except (EOFError, OSError):
                break  # the parent is gone
            if method == "stop":
                conn.send(("ok", None))
                break
            try:
                if method not in _Controller.METHODS:
                    raise ChainStateError(f"unknown control call {method!r}")
                conn.send(("ok", getattr(ctl, method)(*args, **kwargs)))
            except Exception as e:
                try:
                    conn.send(("err", e))
                except Exception:
                    conn.send(("err", ServoSimError(repr(e))))
    finally:
        ctl.stop()


# ---------------------------------------------------------------------------------------------
# the public object


class ServoChain:
    """An emulated chain of Dynamixel servos behind a pty; the SDK opens ``device_path``.

    ``servos``: ``{id: model}`` or :class:`ServoSpec` s (or ``(id, model)`` pairs). One protocol per
    chain (inferred from the models). The servos' Baud Rate registers are set to ``baud_rate``
    and Return Delay Time to ``return_delay_us`` (factory: 57600 bit/s and 500 us).

    Use as a context manager, or ``start()`` / ``stop()``. Inspection and injection calls work
    the same in both isolation modes; ``manual_clock=True`` freezes the physics until
    ``advance(dt_s)`` (replies are still immediate), for exact motion tests.
    """

    def __init__(self, servos: Mapping[int, str | ServoModel] | Iterable[ServoSpec | tuple[int, str]], *,
                 protocol: float | int | None = None, baud_rate: int = 1_000_000, return_delay_us: int = 0,
                 emulate_wire_time: bool = False, isolation: str = "process", manual_clock: bool = False,
                 seed: int = 0, temperature_c: float = 30.0, voltage_v: float | None = None,
                 allow_factory_reset: bool = False, inter_byte_timeout_s: float = 0.01,
                 start_timeout_s: float = 20.0):
        specs = self._specs(servos)
        models = {s.id: get_model(s.model) for s in specs}
        protocols = {m.protocol for m in models.values()}
        if len(protocols) != 1:
            raise ChainConfigError(f"one protocol per chain; these models mix {sorted(p.value for p in protocols)}")
        chain_protocol = protocols.pop()
        if protocol is not None and Protocol.of(protocol) is not chain_protocol:
            raise ChainConfigError(f"protocol {protocol} asked, but the models speak {chain_protocol.value}.0")
        for dxl_id, m in models.items():
            top = 253 if chain_protocol is Protocol.V1 else 252
            if not 0 <= dxl_id <= top:
                raise ChainConfigError(f"servo ID {dxl_id} out of range 0..{top} for protocol {chain_protocol.value}.0")
            try:
                m.baud_register_for(baud_rate)
            except ValueError as e:
                raise ChainConfigError(str(e)) from e
        if not 0 <= return_delay_us <= 508:
            raise ChainConfigError(f"return_delay_us must be 0..508 (register 0..254 x 2 us), not {return_delay_us}")
        if isolation not in ("process", "thread"):
            raise ChainConfigError(f"isolation must be 'process' or 'thread', not {isolation!r}")
        self.config = ChainConfig(
            servos=tuple(ServoSpec(s.id, get_model(s.model).name, s.position_ticks) for s in specs),
            protocol=int(chain_protocol), baud_rate=baud_rate, return_delay_us=return_delay_us,
            emulate_wire_time=emulate_wire_time, manual_clock=manual_clock, seed=seed, temperature_c=temperature_c,
            voltage_v=voltage_v, allow_factory_reset=allow_factory_reset, inter_byte_timeout_s=inter_byte_timeout_s,
        )
        self.isolation = isolation
        self.start_timeout_s = start_timeout_s
        self._local: _Controller | None = None
        self._proc: subprocess.Popen | None = None
        self._conn: Connection | None = None
        self._call_lock = threading.Lock()
        self._path: str | None = None

    @staticmethod
    def _specs(servos) -> list[ServoSpec]:
        if isinstance(servos, Mapping):
            items = [ServoSpec(int(i), m.name if isinstance(m, ServoModel) else str(m)) for i, m in servos.items()]
        else:
            items = []
            for s in servos:
                if isinstance(s, ServoSpec):
                    items.append(s)
                else:
                    dxl_id, m = s
                    items.append(ServoSpec(int(dxl_id), m.name if isinstance(m, ServoModel) else str(m)))
        if not items:
            raise ChainConfigError("a chain needs at least one servo")
        ids = [s.id for s in items]
        dupes = sorted({i for i in ids if ids.count(i) > 1})
        if dupes:
            raise ChainConfigError(f"duplicate servo IDs {dupes}")
        return items

    # -- lifecycle -----------------------------------------------------------------------------

    @property
    def protocol(self) -> Protocol:
        return Protocol.of(self.config.protocol)

    @property
    def baud_rate(self) -> int:
        return self.config.baud_rate

    @property
    def running(self) -> bool:
        return self._path is not None

    @property
    def device_path(self) -> str:
        """The pty slave (``/dev/pts/N``) to give to ``dynamixel_sdk.PortHandler``."""
        if self._path is None:
            raise ChainStateError("the chain is not started: call start() or use it as a context manager")
        return self._path

    def start(self) -> ServoChain:
        if self._path is not None:
            return self
        if self.isolation == "thread":
            self._local = _Controller(self.config)
            self._local.start()
            self._path = self._local.device_path()
            return self
        parent, child = socket.socketpair()
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "gaitdeck.hardware.servo_sim", "--control-fd", str(child.fileno())],
                pass_fds=(child.fileno(),), stdin=subprocess.DEVNULL, close_fds=True)
        finally:
            child.close()
        self._conn = Connection(parent.detach())
        self._conn.send(self.config)
        if not self._conn.poll(self.start_timeout_s):
            self._kill()
            raise ChainStateError(f"the emulator process did not start within {self.start_timeout_s} s")
        status, value = self._conn.recv()
        if status != "ok":
            self._kill()
            raise value
        self._path = value
        return self

    def stop(self) -> None:
        if self._local is not None:
            self._local.stop()
            self._local = None
        if self._conn is not None:
            try:
                with self._call_lock:
                    self._conn.send(("stop", (), {}))
                    if self._conn.poll(2.0):
                        self._conn.recv()
            except (OSError, EOFError):
                pass
            self._kill()
        self._path = None

    def _kill(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        if self._proc is not None:
            try:
                self._proc.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait(timeout=3.0)
            self._proc = None

    def __enter__(self) -> ServoChain:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def __del__(self):
        try:
            self.stop()
        except Exception:
            pass

    def _call(self, method: str, *args, **kwargs):
        if self._local is not None:
            return getattr(self._local, method)(*args, **kwargs)
        if self._conn is None:
            raise ChainStateError("the chain is not started: call start() or use it as a context manager")
        with self._call_lock:
            try:
                self._conn.send((method, args, kwargs))
                if not self._conn.poll(10.0):
                    raise ChainStateError(f"the emulator process did not answer {method}() within 10 s")
                status, value = self._conn.recv()
            except (EOFError, OSError) as e:
                raise ChainStateError(f"the emulator process is gone ({e!r})") from e
        if status != "ok":
            raise value
        return value

    # -- inspection ----------------------------------------------------------------------------

    def sync(self, timeout_s: float = 2.0) -> None:
        """Wait until the emulator has processed every byte already written to the port.

        Broadcast instructions (SYNC_WRITE, ACTION...) get no reply, so without this an
        inspection call could overtake them.
        """
        self._call("sync", timeout_s)

    @property
    def scheduling(self) -> str:
        """How the emulator is scheduled: ``'SCHED_FIFO 10'`` in its own process where the OS
        allows it, else ``'normal (...)'`` with the reason."""
        return self._call("get_scheduling")

    @property
    def ids(self) -> list[int]:
        """Current IDs (a WRITE to ID changes them)."""
        return self._call("ids")

    def state(self, dxl_id: int) -> ServoState:
        return self._call("state", dxl_id)

    def states(self) -> dict[int, ServoState]:
        return self._call("states")

    def read_register(self, dxl_id: int, name: str) -> int:
        """A control-table item by name or role (``'goal_position'``, ``'speed_limit'``), raw."""
        return self._call("read_register", dxl_id, name)

    def write_register(self, dxl_id: int, name: str, value: int) -> None:
        """Set an item directly, bypassing the access rules (test setup)."""
        self._call("write_register", dxl_id, name, value)

    def stats(self) -> BusStats:
        return self._call("stats")

    def packet_log(self, last: int | None = None) -> list[LoggedPacket]:
        return self._call("packet_log", last)

    def reset(self) -> None:
        """Power-cycle all servos to the chain's start state; clear faults, loads, stats, log."""
        self._call("reset")

    # -- physics hooks -------------------------------------------------------------------------

    def set_load(self, dxl_id: int, torque_nm: float) -> None:
        """Torque the servo must give [N m], + counter-clockwise (toward increasing ticks)."""
        self._call("set_load", dxl_id, float(torque_nm))

    def set_loads(self, torques_nm: Mapping[int, float]) -> None:
        """Several loads in one call (one round trip to the emulator process)."""
        self._call("set_loads", {int(k): float(v) for k, v in torques_nm.items()})

    def set_temperature(self, dxl_id: int, temperature_c: float) -> None:
        self._call("set_temperature", dxl_id, float(temperature_c))

    def set_voltage(self, voltage_v: float, dxl_id: int | None = None) -> None:
        """Supply voltage [V] of one servo or of all; speed and stall torque scale with it."""
        self._call("set_voltage", float(voltage_v), dxl_id)

    def set_present_position(self, dxl_id: int, ticks: float) -> None:
        self._call("set_present_position", dxl_id, float(ticks))

    def advance(self, dt_s: float) -> None:
        """Move the manual clock forward [s] (chains built with ``manual_clock=True``)."""
        self._call("advance", float(dt_s))

    # -- faults --------------------------------------------------------------------------------

    def inject(self, dxl_id: int, fault: Fault | str, *, count: int | None = None, probability: float = 1.0,
               delay_s: float = 0.1, error_bits: int = 0, noise: bytes = b"\x00\x55\xaa\xff\x13") -> None:
        """Make a servo misbehave on the bus.

        ``count``: how many replies (for DISAPPEAR: instructions) it affects; None until
        ``clear_faults``. ``probability``: chance per reply (the chain's ``seed`` makes it
        repeatable). ``delay_s`` for LATE_REPLY (the SDK gives up after about 34 ms at 1 Mbps),
        ``error_bits`` for ERROR_BIT (1.0: :class:`P1ErrorBit`; 2.0: the whole error byte, e.g.
        ``P2_ALERT``), ``noise`` for NOISE.
        """
        self._call("inject", dxl_id, Fault(fault), count=count, probability=probability, delay_s=delay_s,
                   error_bits=int(error_bits), noise=bytes(noise))

    def clear_faults(self, dxl_id: int | None = None) -> None:
        self._call("clear_faults", dxl_id)


# ---------------------------------------------------------------------------------------------
# standalone use


def _parse_ids(text: str) -> list[int]:
    ids: list[int] = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            ids += range(int(a), int(b) + 1)
        elif part:
            ids.append(int(part))
    return ids


def main(argv: list[str] | None = None) -> int:
    """``python -m gaitdeck.hardware.servo_sim --model EX-106+ --ids 1-18``: print the device, serve."""
    p = argparse.ArgumentParser(prog="python -m gaitdeck.hardware.servo_sim",
                                description="Serve an emulated Dynamixel chain on a pty until interrupted.")
    p.add_argument("--control-fd", type=int, help=argparse.SUPPRESS)
    p.add_argument("--model", default="EX-106+", help="servo model (EX-106+, RX-64, RX-28, MX-106(2.0))")
    p.add_argument("--ids", default="1-18", help="servo IDs, e.g. 1-12 or 1,2,5-8")
    p.add_argument("--baud", type=int, default=1_000_000, help="bit rate the servos are set to [bit/s]")
    p.add_argument("--return-delay-us", type=int, default=0, help="Return Delay Time of every servo [us]")
    p.add_argument("--wire-time", action="store_true", help="hold replies back by the bytes' time on the wire")
    args = p.parse_args(argv)
    if args.control_fd is not None:
        _child_main(args.control_fd)
        return 0
    chain = ServoChain({i: args.model for i in _parse_ids(args.ids)}, baud_rate=args.baud,
                       return_delay_us=args.return_delay_us, emulate_wire_time=args.wire_time, isolation="thread")
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with chain:
        print(chain.device_path, flush=True)
        try:
            while not stop.wait(0.5):
                pass
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    # run the importable module's main, so that pickled values name gaitdeck.hardware.servo_sim, not __main__
    from gaitdeck.hardware.servo_sim import main as _main

    sys.exit(_main())
