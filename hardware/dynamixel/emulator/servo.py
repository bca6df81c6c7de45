"""One emulated servo: its control table with the manual's access rules, its motion and its errors.

Each servo has the control table of its model (:mod:`..models`) with the manual's access rules:
writing a read-only item is refused (1.0: Range Error bit, since Protocol 1.0 has no access
error; 2.0: Access Error), so is an EEPROM item while torque is on (2.0, the manual's ROM lock)
or while Lock (47) is set (1.0; once set, Lock stays 1 until power-off, a write of 0 included),
a value out of the item's range (Range / Data Range Error) and a goal outside the angle limits,
even one past the position range (1.0: Angle Limit Error bit; 2.0: Data Limit Error). A refused
write changes nothing.

Motion: with torque on, the position moves toward Goal Position at the speed limit (Moving Speed
or Profile Velocity; 0 means the motor's no-load speed), capped by the DC-motor line
``w_no_load (1 - |tau| / tau_stall)`` at the present load torque, both scaled by supply voltage
over the datasheet's voltage. The state is advanced lazily to the clock's time whenever it is
read or changed, which is exact for this piecewise-constant motion. The load a servo carries is
set from outside (the physics or the gait engine says what torque the servo gives); current is
``load / k_t`` (``k_t`` = stall torque / stall current) in the model's units, Present Load is
``load / stall torque`` in 1/1023. A load above the torque limit stalls the servo and raises the
overload error; temperature above Temperature Limit and voltage outside the voltage limits raise
their errors. Errors in Shutdown shut the servo down as the manual says: 1.0 sets Torque Limit to
0, 2.0 clears Torque Enable and latches Hardware Error Status (alert bit in every status) until
REBOOT.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..models import Area, DynamixelModel, Field
from ..packets import P2_ALERT, HardwareErrorBit, Instruction, P1ErrorBit, P2Error, Protocol, from_le
from .config import ChainConfig, ServoSpec

if TYPE_CHECKING:
    from .bus import FaultRule

__all__ = ["ServoState", "EmulatedServo"]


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


class EmulatedServo:
    """Control-table memory, access rules, motion and error state of one servo.

    Raw units at this edge (ticks, register values); ``now`` is the physics clock [s].
    """

    def __init__(self, model: DynamixelModel, spec: ServoSpec, cfg: ChainConfig, now: float):
        self.model = model
        self.protocol = model.protocol
        self.spec = spec
        self.cfg = cfg
        self.faults: list[FaultRule] = []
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
