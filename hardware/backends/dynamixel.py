"""The real Dynamixel bus, through the official dynamixel-sdk (Protocol 1.0 and 2.0).

One class over one bus, ~660 lines: its bring-up, tick and fault tracking share the servos'
state. The SDK's port and its timing are in :mod:`dynamixel_port`, a servo's runtime state in
:mod:`dynamixel_servo`.

Joint <-> servo: the profile's servo map (``profile.servo_map``) gives each joint's servos (ID,
direction, offset, model) and the joint's gear ratio; the servo angle from its centre tick is
``offset + direction * gear_ratio * joint`` (:class:`~gaitdeck.kinematics.profile.MappedServo`),
ticks follow from the model's resolution (``dynamixel.models``). A measured joint is the mean of its
servos.

One tick (:meth:`DynamixelBackend.step`):

1. **One GroupSyncWrite** with every servo's goal position, so both servos of a synchronized
   pair get their goals in the same packet (they would fight otherwise). Goals are clamped to
   what the servo can do (its position range and the angle limits read at ``open``).
2. **Reads in rotation**, joint by joint (both servos of a pair in the same tick), as many as fit
   in the bus budget (``bus_budget_s``, 2.5 ms of wire time at the bus's baud rate with the sync
   write counted). Protocol 1.0 servos have no usable BULK_READ in SDK 4.1 (TypeError) and the
   EX-106+ none at all, so each servo is read by a READ of one block from Present Position to
   Present Current (EX-106+: 36..57, 22 bytes; MX-106 2.0: 126..135), or of the position alone
   in the rounds that skip the current (``current_every``). Joints not read this tick are NaN in
   the :class:`Measurement` (the last values are in :attr:`DynamixelBackend.last_position_rad`).

Faults (never an exception out of ``step``): every fault *condition* active at a tick is in
that tick's ``Measurement.faults``, until it clears (so an engine reset while a servo is still
missing faults again at once):

- ``no_reply``: ``miss_limit`` consecutive reads of a servo without an answer, and none for
  ``no_reply_after_s`` (a late or lost reply is tolerated: a loaded host stalls the pty for up
  to ~160 ms, a real bus under EMI loses one now and then). While it lasts the servo is polled
  only every ``retry_interval_s`` (each miss costs a reply timeout).
- ``checksum``: the same, when most of those replies came corrupt (bad checksum / CRC, cut short).
- ``servo_error``: a status reply with error bits (1.0: overload, overheating, voltage...; 2.0:
  the alert bit, with the Hardware Error Status read once to say why).
- ``pair_mismatch``: the two servos of a pair disagree by more than ``pair_tolerance_rad`` at the
  joint for ``miss_limit`` reads in a row (a slipped horn or gear, a wrong offset: they fight).
- ``goal_clamped``: a goal beyond the servo's range was clamped to it (``describe()`` warns at
  construction when a joint's limits do not fit a servo's range through its offset).
- ``bad_goal``: a non-finite goal; the servo keeps its last goal.
- ``device_lost``: the port raised (unplugged adapter, closed pty); no more bus traffic, for good.

``open`` pings every mapped servo (missing ones: :class:`BackendError` naming the IDs and
joints), writes the servo map's ``registers`` (compliance, Return Delay Time 0, Torque Limit...;
an EEPROM item only when it differs, and a 2.0 servo whose torque is already on keeps its EEPROM
values, with a warning) and reads each back (a value that does not stick: :class:`BackendError`
naming the servo and the item), reads the angle limits, sets goals to the
present positions, a slow speed limit (``stand_speed``), torque on, goals to the stand pose,
waits until the servos are there, then sets the walking speed limit. ``close`` keeps torque on
unless ``release=True``.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

import numpy as np

from ...kinematics.profile import JOINTS, LEGS, MappedServo, RobotProfile, ServoMap, default_profile
from ..dynamixel.packets import HardwareErrorBit, P2_ALERT, Protocol, describe_error
from ..dynamixel.models import Area, DynamixelModel, UnknownModelError, get_model
from .base import Backend, BackendError, BackendFault, JointCommand, Measurement
from .bus_options import BusOptions
from .dynamixel_port import link_errors, load_sdk, port_class, usb_latency_timer_ms
from .dynamixel_servo import ServoRead, ServoState

__all__ = ["BusOptions", "DynamixelBackend", "link_errors"]

# ---------------------------------------------------------------------------------------------
# the backend


class DynamixelBackend(Backend):
    """A Dynamixel bus through ``dynamixel_sdk`` (see the module docstring for the tick and faults).

    profile: robot profile with a servo map (default: the shipped CHARLI-2 profile).
    device: serial port (``/dev/ttyUSB0``, or an emulated chain's pty).
    options: the bus's tuning (:class:`~gaitdeck.hardware.backends.bus_options.BusOptions`).
    clock, sleep: time source [s] and wait (an emulated chain on a manual clock passes its own).
    """

    name = "dynamixel"
    #: reply timeout while opening [ms]
    OPEN_REPLY_TIMEOUT_MS = 100.0

    def __init__(self, profile: RobotProfile | None = None, device: str = "/dev/ttyUSB0",
                 options: BusOptions | None = None, *,
                 clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep):
        self.profile = profile or default_profile()
        smap: ServoMap | None = self.profile.servo_map
        if smap is None:
            raise BackendError(f"profile {self.profile.name!r} has no servo_map: the bus backends need one "
                               "(joint -> Dynamixel IDs, directions, offsets)")
        self.servo_map = smap
        self.device = device
        self.options = opts = options or BusOptions()
        self.baud = int(opts.baud or smap.baud_rate)
        try:
            self.protocol = Protocol.of(opts.protocol if opts.protocol is not None else smap.protocol)
        except ValueError as e:
            raise BackendError(f"protocol: {e}") from e
        self.clock, self.sleep = clock, sleep
        reply_timeout_ms = opts.reply_timeout_ms
        if reply_timeout_ms is None:
            latency = usb_latency_timer_ms(device)
            reply_timeout_ms = 2 * (16.0 if latency is None else latency) + 2.0  # the SDK's formula
        self.reply_timeout_ms = float(reply_timeout_ms)

        self.servos = [ServoState(s, self._model_of(s)) for s in smap.servos]
        self._by_id = {s.id: s for s in self.servos}
        goal_fields = {(s.model.field("goal_position").address, s.model.field("goal_position").size)
                       for s in self.servos}
        if len(goal_fields) != 1:
            raise BackendError(f"servo models {sorted({s.model.name for s in self.servos})} keep Goal Position at "
                               f"different addresses {sorted(goal_fields)}: one sync write per tick needs one")
        self._goal_address, self._goal_size = goal_fields.pop()
        # the read rotation: one job per joint, its servos read in the same tick
        self._jobs = [(li, ji, [s for s in self.servos if s.cfg.leg_index == li and s.cfg.joint_index == ji])
                      for li in range(len(LEGS)) for ji in range(len(JOINTS))]
        self._jobs = [j for j in self._jobs if j[2]]
        self._check_registers()
        self.warnings = self._range_warnings()

        self._port = None
        self._ph = None
        self._group = None
        self._opened = False
        self._lost: BackendFault | None = None
        self._faults: dict[tuple[int | None, str], BackendFault] = {}
        self._faults_lock = threading.Lock()  # describe() may run in another thread than step()
        self._pair_streak: dict[tuple[int, int], int] = {}
        self._next_job = 0
        self._round = 0
        self._step_started = 0.0
        self.last_position_rad = np.full((2, 6), np.nan)
        self.last_current_a = np.full((2, 6), np.nan)
        self.stats = {"ticks": 0, "reads": 0, "missed": 0, "corrupt": 0, "clamped": 0, "sync_writes": 0}

    # -- construction helpers ----------------------------------------------------------------

    def _model_of(self, s: MappedServo) -> DynamixelModel:
        try:
            model = get_model(s.model)
        except UnknownModelError as e:
            raise BackendError(f"servo {s.id} ({s.name}): {e}") from e
        if model.protocol is not self.protocol:
            raise BackendError(f"servo {s.id} ({s.name}) is an {model.name}, which speaks Protocol "
                               f"{model.protocol.value}.0, but the bus is set to Protocol {self.protocol.value}.0")
        return model

    def _range_warnings(self) -> list[str]:
        out = []
        for s in self.servos:
            j = s.cfg.joint_index
            ends = [s.ticks_of(q) for q in (self.profile.joint_min_rad[j], self.profile.joint_max_rad[j])]
            if min(ends) < -0.5 or max(ends) > s.model.position_max_tick + 0.5:
                out.append(f"servo {s.id} ({s.cfg.name}): the joint limits need ticks {min(ends):.0f}..{max(ends):.0f}, "
                           f"beyond the {s.model.name}'s 0..{s.model.position_max_tick}: goals there are clamped "
                           "(check offset_deg in the servo map)")
        return out

    # -- joint <-> servo ----------------------------------------------------------------------

    def goal_ticks(self, goal_rad: np.ndarray) -> dict[int, int]:
        """{servo ID: Goal Position [tick]} for (2, 6) joint goals [rad], clamped as ``step`` does."""
        goal = np.asarray(goal_rad, dtype=float)
        return {s.id: self._clamp(s, s.ticks_of(goal[s.cfg.leg_index, s.cfg.joint_index]))[0] for s in self.servos}

    def joint_rad(self, dxl_id: int, ticks: int) -> float:
        """The joint angle [rad] a servo's position [tick] means."""
        return self._by_id[dxl_id].joint_rad_of(ticks)

    # -- bus cost model (wire time at the baud rate) ---------------------------------------

    def _wire_s(self, nbytes: int) -> float:
        return nbytes * 10.0 / self.baud

    def _read_cost_s(self, read: ServoRead) -> float:
        if self.protocol is Protocol.V1:
            return self._wire_s(8 + 6 + read.length)
        return self._wire_s(14 + 11 + read.length)

    def sync_write_cost_s(self) -> float:
        head = 8 if self.protocol is Protocol.V1 else 14
        return self._wire_s(head + len(self.servos) * (1 + self._goal_size))

    # -- SDK calls ---------------------------------------------------------------------------

    def _txrx(self, fn, *args, attempts: int = 1):
        """An SDK transaction, retried on a timeout (open only); link errors propagate."""
        sdk = load_sdk()
        for k in range(attempts):
            try:
                result = fn(self._port, *args)
            except IndexError:  # SDK 4.1 indexes the data of a 2.0 error reply that has none
                self._port.is_using = False
                result = None
            except BaseException:
                if self._port is not None:
                    self._port.is_using = False
                raise
            comm = None if result is None else result if isinstance(result, int) else result[-2]
            if comm == sdk.COMM_SUCCESS or k == attempts - 1:
                return result
        return result

    def _write(self, s: ServoState, role: str, value: int, what: str) -> None:
        """Unicast write with a reply (open / close); refusal -> BackendError."""
        sdk = load_sdk()
        f = s.model.field(role)
        fn = {1: self._ph.write1ByteTxRx, 2: self._ph.write2ByteTxRx, 4: self._ph.write4ByteTxRx}[f.size]
        result = self._txrx(fn, s.id, f.address, int(value) & ((1 << 8 * f.size) - 1), attempts=3)
        comm, err = (sdk.COMM_RX_CORRUPT, 0) if result is None else result
        if comm != sdk.COMM_SUCCESS or err:
            why = self._ph.getTxRxResult(comm) if comm != sdk.COMM_SUCCESS else describe_error(self.protocol, err)
            raise BackendError(f"servo {s.id} ({s.cfg.name}): writing {what} ({f.name} = {value}) failed: {why}")

    def _read_value(self, s: ServoState, role: str, attempts: int = 3) -> int:
        sdk = load_sdk()
        f = s.model.field(role)
        result = self._txrx(self._ph.readTxRx, s.id, f.address, f.size, attempts=attempts)
        if result is None or result[1] != sdk.COMM_SUCCESS or len(result[0]) != f.size:
            why = "corrupt reply" if result is None else self._ph.getTxRxResult(result[1])
            raise BackendError(f"servo {s.id} ({s.cfg.name}): reading {f.name} failed: {why}")
        s.last_reply_s = self.clock()  # bring-up takes seconds on a loaded host: its replies count
        return int.from_bytes(bytes(result[0]), "little", signed=f.signed)

    def _drain_line(self, quiet_s: float) -> None:
        """Read and drop bytes until none has come for ``quiet_s`` [s, wall clock: the bytes do]."""
        self._port.clearPort()
        last = time.monotonic()
        while time.monotonic() - last < quiet_s:
            if self._port.ser.in_waiting:
                self._port.clearPort()
                last = time.monotonic()
            time.sleep(0.002)

    def _sync_write(self, role: str, values: dict[int, int]) -> int:
        sdk = load_sdk()
        f = self.servos[0].model.field(role)
        group = sdk.GroupSyncWrite(self._port, self._ph, f.address, f.size)
        for dxl_id, v in values.items():
            group.addParam(dxl_id, list(int(v).to_bytes(f.size, "little", signed=f.signed)))
        return self._txrx(lambda _port: group.txPacket())

    # -- open / close ------------------------------------------------------------------------

    def open_port(self):
        """Open the serial port (and close one already open); no bus traffic yet. ``open`` and the
        calibration use it."""
        if self._port is not None:  # opened again (e.g. after a fall in a simulation)
            self._close_port()
        port = port_class()(self.device)
        port.reply_timeout_ms = self.reply_timeout_ms
        try:
            if not port.openPort() or not port.setBaudRate(self.baud):
                raise BackendError(f"cannot open {self.device} at {self.baud} bit/s (not a standard rate?)")
        except link_errors() as e:
            raise BackendError(f"cannot open {self.device}: {e}") from e
        self._port, self._ph = port, load_sdk().PacketHandler(float(self.protocol.value))
        return port

    def open(self, stand_rad: np.ndarray) -> Measurement:
        stand = np.asarray(stand_rad, dtype=float)
        if stand.shape != (2, 6) or not np.all(np.isfinite(stand)):
            raise BackendError(f"stand_rad: need a finite (2, 6) array, got shape {stand.shape}")
        port = self.open_port()
        self._reset_state()
        # bring-up is not real time: wait longer for each reply (and retry), so that one late reply
        # (a loaded host delays a pty by up to ~160 ms) does not fail it
        port.reply_timeout_ms = max(self.reply_timeout_ms, self.OPEN_REPLY_TIMEOUT_MS)
        try:
            self._bring_up(stand)
        except link_errors() as e:
            self._close_port()
            raise BackendError(f"{self.device} failed while opening: {e}") from e
        except BaseException:
            self._close_port()
            raise
        port.reply_timeout_ms = self.reply_timeout_ms
        self._opened = True
        return self._full_measurement()

    def _reset_state(self) -> None:
        self._lost = None
        with self._faults_lock:
            self._faults.clear()
        self._pair_streak.clear()
        self._next_job = self._round = 0
        now = self.clock()
        for s in self.servos:
            s.misses = s.corrupt = s.error = 0
            s.next_poll_s = 0.0
            s.last_reply_s = now

    def _bring_up(self, stand: np.ndarray) -> None:
        sdk = load_sdk()
        missing, wrong = [], []
        for s in self.servos:
            result = self._txrx(self._ph.ping, s.id, attempts=3)
            if result is None or result[1] != sdk.COMM_SUCCESS:
                missing.append(s)
            elif result[0] != s.model.model_number:
                wrong.append(f"{s.id} ({s.cfg.name}) is model number {result[0]}, the map says {s.model.name} "
                             f"({s.model.model_number})")
        if missing:
            raise BackendError(f"servos not answering on {self.device} at {self.baud} bit/s, Protocol "
                               f"{self.protocol.value}.0: IDs {[s.id for s in missing]} "
                               f"({', '.join(s.cfg.name for s in missing)})")
        if wrong:
            raise BackendError("servo models differ from the servo map: " + "; ".join(wrong))
        present = {}
        for s in self.servos:
            if self._read_value(s, "status_return_level") != 2:  # the writes below need their replies
                f = s.model.field("status_return_level")
                for _ in range(3):  # a write with no reply: check it took, retry (a loaded host drops bytes late)
                    self._txrx(self._ph.write1ByteTxOnly, s.id, f.address, 2)
                    # the servo may answer this write under its new level: drop that reply, or the
                    # SDK takes it for the next read's (its checksum byte read as the value). It
                    # comes within a reply timeout, which a fixed pause does not bound (a 16 ms
                    # USB latency timer, a loaded host): wait for a quiet line instead
                    self._drain_line(self.OPEN_REPLY_TIMEOUT_MS / 1e3)
                    if self._read_value(s, "status_return_level") == 2:
                        break
                else:
                    raise BackendError(f"servo {s.id} ({s.cfg.name}): cannot set Status Return Level to 2")
            if self.protocol is Protocol.V2 and self._read_value(s, "operating_mode") != 3:
                raise BackendError(f"servo {s.id} ({s.cfg.name}) is not in position control (Operating Mode 3)")
            self._set_registers(s)
            lo, hi = self._read_value(s, "min_position"), self._read_value(s, "max_position")
            if self.protocol is Protocol.V1 and (lo, hi) == (0, 0):
                raise BackendError(f"servo {s.id} ({s.cfg.name}) is in wheel mode (both angle limits 0)")
            s.lo_tick, s.hi_tick = max(0, lo), min(s.model.position_max_tick, hi)
            present[s.id] = self._clamp(s, self._read_value(s, "present_position"))[0]
        # no jump at torque on: goals at the present positions first, a slow speed, then torque
        self._check_comm(self._sync_write("goal_position", present), "goals at the present positions")
        for s in self.servos:
            s.goal_tick = present[s.id]
            self._write(s, "speed_limit", self._speed_raw(s, self.servo_map.stand_speed_rad_s), "the stand speed limit")
            self._write(s, "torque_enable", 1, "torque on")
        goals = {s.id: self._clamp(s, s.ticks_of(stand[s.cfg.leg_index, s.cfg.joint_index]))[0] for s in self.servos}
        self._check_comm(self._sync_write("goal_position", goals), "goals at the stand pose")
        for s in self.servos:
            s.goal_tick = goals[s.id]
        self._wait_for_stand(present, goals)
        walk = self.servo_map.walk_speed_rad_s
        for s in self.servos:  # 0: no limit (1.0: the motor's maximum; 2.0: Velocity Limit)
            self._write(s, "speed_limit", 0 if walk is None else self._speed_raw(s, walk), "the walking speed limit")
        self._group = sdk.GroupSyncWrite(self._port, self._ph, self._goal_address, self._goal_size)
        for s in self.servos:
            self._group.addParam(s.id, self._goal_bytes(s.goal_tick))

    def _check_registers(self) -> None:
        """Every servo model has each register of the servo map, writable, the value in its range."""
        for s in self.servos:
            for name, value in self.servo_map.registers.items():
                where = f"servo {s.id} ({s.cfg.name}): servo_map.registers.{name}"
                if not s.model.has(name):
                    raise BackendError(f"{where}: the {s.model.name} has no such control-table item")
                f = s.model.field(name)
                lo, hi = (f.lo, f.hi) if f.lo is not None else (0, (1 << 8 * f.size) - 1)
                if not f.writable or not lo <= value <= hi:
                    raise BackendError(f"{where}: {value} cannot be written to {f.name} ({f.address}): "
                                       + ("read-only" if not f.writable else f"allowed {lo}..{hi}"))

    def _set_registers(self, s: ServoState) -> None:
        """Write the servo map's registers (an EEPROM item only when it differs), then read each back."""
        torque_on = None
        for name, value in self.servo_map.registers.items():
            f = s.model.field(name)
            if f.area is Area.EEPROM and self._read_value(s, name) == value:
                continue  # EEPROM wears: no write needed
            if f.area is Area.EEPROM and self.protocol is Protocol.V2:
                torque_on = self._read_value(s, "torque_enable") == 1 if torque_on is None else torque_on
                if torque_on:
                    self.warnings.append(f"servo {s.id} ({s.cfg.name}): {f.name} ({f.address}) left as is (EEPROM "
                                         "is locked while torque is on, and torque is not cut)")
                    continue
            self._write(s, name, value, f"servo_map.registers.{name}")
            got = self._read_value(s, name)
            if got != value:
                raise BackendError(f"servo {s.id} ({s.cfg.name}): {f.name} ({f.address}) reads {got} after writing "
                                   f"{value} (servo_map.registers.{name}): the servo did not take it; refusing to "
                                   "start" + (" (is Lock (47) set? it clears only at power-off)"
                                              if f.area is Area.EEPROM and s.model.has("lock") else ""))

    @staticmethod
    def _speed_raw(s: ServoState, speed_rad_s: float) -> int:
        """Speed limit register value for a servo-shaft speed [rad/s], at least 1 (0 means no limit)."""
        f = s.model.field("speed_limit")
        hi = 1023 if s.model.protocol is Protocol.V1 else f.hi  # 1.0 joint mode: 0..1023
        return min(max(1, s.model.rad_s_to_speed_raw(speed_rad_s)), hi)

    def _check_comm(self, comm: int, what: str) -> None:
        if comm != load_sdk().COMM_SUCCESS:
            raise BackendError(f"sync write of {what} failed: {self._ph.getTxRxResult(comm)}")

    def _wait_for_stand(self, present: dict[int, int], goals: dict[int, int]) -> None:
        """Wait until every servo is within ``settle_tolerance_rad`` of its stand goal."""
        speed = self.servo_map.stand_speed_rad_s
        far = max(abs(goals[i] - present[i]) / self._by_id[i].model.ticks_per_rad for i in goals)
        timeout = self.options.open_timeout_s
        if timeout is None:
            timeout = far / speed * 1.5 + 2.0
        start = self.clock()
        waiting = list(self.servos)
        while True:
            waiting = [s for s in waiting
                       if abs(self._read_value(s, "present_position") - s.goal_tick) / s.model.ticks_per_rad
                       > self.options.settle_tolerance_rad]
            if not waiting:
                return
            if self.clock() - start > timeout:
                raise BackendError(f"servos did not reach the stand pose within {timeout:.1f} s: IDs "
                                   f"{[s.id for s in waiting]} ({', '.join(s.cfg.name for s in waiting)})")
            self.sleep(0.02)

    def _full_measurement(self) -> Measurement:
        """Every servo read once (after open)."""
        t = self.clock()
        pos, cur, faults = np.full((2, 6), np.nan), np.full((2, 6), np.nan), []
        try:
            for li, ji, servos in self._jobs:
                self._read_joint(li, ji, servos, servos, self.options.current_every > 0, pos, cur, t)
        except link_errors() as e:
            self._device_lost(e)
        faults = self._fault_list()
        return Measurement(t, pos, cur, faults=faults)

    def close(self, release: bool = False) -> None:
        """Close the port. Torque stays on (the servos hold their last goals) unless ``release``."""
        if self._port is None:
            return
        if release and self._lost is None:
            try:
                comm = self._sync_write("torque_enable", {s.id: 0 for s in self.servos})
                if comm != load_sdk().COMM_SUCCESS:
                    raise BackendError(f"torque off failed: {self._ph.getTxRxResult(comm)}")
            except link_errors():
                pass  # the device is gone: nothing holds the servos anyway
        self._close_port()
        self._opened = False

    def _close_port(self) -> None:
        try:
            self._port.closePort()
        except (AttributeError, *link_errors()):
            pass
        self._port = None

    # -- the tick ----------------------------------------------------------------------------

    def step(self, cmd: JointCommand, dt_s: float) -> Measurement:
        goal = np.asarray(cmd.goal_rad, dtype=float)
        if goal.shape != (2, 6):
            raise ValueError(f"goal_rad: need shape (2, 6), got {goal.shape}")
        if not self._opened:
            raise BackendError("step() before open()")
        self._step_started = time.perf_counter()
        t = self.clock()
        pos, cur = np.full((2, 6), np.nan), np.full((2, 6), np.nan)
        self.stats["ticks"] += 1
        if self._lost is None:
            try:
                self._write_goals(goal)
                self._read_some(pos, cur, t)
            except link_errors() as e:
                self._device_lost(e)
        return Measurement(t, pos, cur, faults=self._fault_list())

    def _goal_bytes(self, tick: int) -> list[int]:
        # SDK 4.1 does not byte-stuff 2.0 packets; a clamped goal (0..4095: high byte <= 0x0F, then
        # zeros) after an ID (<= 252) can never put FF FF FD on the wire, so none is needed
        return list(int(tick).to_bytes(self._goal_size, "little", signed=True))

    def _clamp(self, s: ServoState, ticks: float) -> tuple[int, bool]:
        t = round(ticks)
        c = min(max(t, s.lo_tick), s.hi_tick)
        return c, c != t

    def _write_goals(self, goal: np.ndarray) -> None:
        for s in self.servos:
            q = goal[s.cfg.leg_index, s.cfg.joint_index]
            if not math.isfinite(q):
                self._raise(s, "bad_goal", f"goal {q} is not finite; servo {s.id} keeps its last goal")
                continue
            self._clear(s, "bad_goal")
            tick, clamped = self._clamp(s, s.ticks_of(q))
            if clamped:
                self.stats["clamped"] += 1
                self._raise(s, "goal_clamped", f"goal {q:.4f} rad needs tick {s.ticks_of(q):.0f}, clamped to {tick} "
                                               f"(servo range {s.lo_tick}..{s.hi_tick})")
            else:
                self._clear(s, "goal_clamped")
            if tick != s.goal_tick:
                s.goal_tick = tick
                self._group.changeParam(s.id, self._goal_bytes(tick))
        comm = self._txrx(lambda _port: self._group.txPacket())
        self.stats["sync_writes"] += 1
        if comm != load_sdk().COMM_SUCCESS:  # the port took fewer bytes than the packet: the link is failing
            raise OSError(f"sync write of the goals failed: {self._ph.getTxRxResult(comm)}")

    def _read_some(self, pos: np.ndarray, cur: np.ndarray, t: float) -> None:
        """Read joints in rotation until the bus budget of this tick is spent (at least one)."""
        remaining = self.options.bus_budget_s - self.sync_write_cost_s()
        spent_any = False
        limit = self.options.step_time_limit_s
        for _ in range(len(self._jobs)):
            if spent_any and limit is not None and time.perf_counter() - self._step_started > limit:
                break
            li, ji, servos = self._jobs[self._next_job]
            with_current = self.options.current_every > 0 and self._round % self.options.current_every == 0
            due = [s for s in servos if t >= s.next_poll_s]
            cost = sum(self._read_cost_s(s.read_cur if with_current else s.read_pos) for s in due)
            if spent_any and cost > remaining:
                break
            self._read_joint(li, ji, servos, due, with_current, pos, cur, t)
            remaining -= cost
            spent_any = spent_any or bool(due)
            self._next_job += 1
            if self._next_job == len(self._jobs):
                self._next_job = 0
                self._round += 1

    def _read_joint(self, li: int, ji: int, servos: list[ServoState], due: list[ServoState], with_current: bool,
                    pos: np.ndarray, cur: np.ndarray, t: float) -> None:
        """Read the ``due`` servos of one joint (``servos``: all of them); fill ``pos`` and ``cur``."""
        angles, currents = [], []
        for s in due:
            value = self._read_servo(s, s.read_cur if with_current else s.read_pos, t)
            if value is None:
                continue
            angles.append(value[0])
            if value[1] is not None:
                currents.append(value[1])
        if angles:
            pos[li, ji] = self.last_position_rad[li, ji] = float(np.mean(angles))
        if len(currents) == len(servos):  # the joint's current is the sum over all its servos
            cur[li, ji] = self.last_current_a[li, ji] = float(sum(currents))
        if len(servos) == 2 and len(angles) == 2:
            self._check_pair(li, ji, servos, abs(angles[0] - angles[1]))

    def _read_servo(self, s: ServoState, read: ServoRead, t: float) -> tuple[float, float | None] | None:
        """One READ of a servo -> (joint angle [rad], joint-sense current [A] or None), or None."""
        sdk = load_sdk()
        self.stats["reads"] += 1
        result = self._txrx(self._ph.readTxRx, s.id, read.address, read.length)
        if result is None:
            data, comm, err = [], sdk.COMM_RX_CORRUPT, 0
        else:
            data, comm, err = result
        if comm == sdk.COMM_SUCCESS:
            self._on_reply(s, err)
            if len(data) == read.length:
                s.misses = s.corrupt = 0
                s.last_reply_s = t
                self._clear(s, "no_reply")
                self._clear(s, "checksum")
                ticks = read.value(data, read.position)
                current = None
                if read.current is not None:
                    current = s.cfg.direction * s.model.current_raw_to_a(read.value(data, read.current))
                return s.joint_rad_of(ticks), current
            if err:
                return None  # an error reply without data: the servo is there (servo_error says why)
            comm = sdk.COMM_RX_CORRUPT  # a reply of the wrong length (a stale one): as corrupt
        s.misses += 1
        self.stats["missed"] += 1
        if comm == sdk.COMM_RX_CORRUPT:
            s.corrupt += 1
            self.stats["corrupt"] += 1
        if s.misses >= self.options.miss_limit and t - s.last_reply_s >= self.options.no_reply_after_s:
            s.next_poll_s = t + self.options.retry_interval_s
            code = "checksum" if 2 * s.corrupt > s.misses else "no_reply"
            other = "no_reply" if code == "checksum" else "checksum"
            self._clear(s, other)
            self._raise(s, code, f"servo {s.id} ({s.cfg.name}): {s.misses} reads in a row without a valid reply "
                                 f"({s.corrupt} corrupt; last: {self._ph.getTxRxResult(comm)})")
        return None

    def _on_reply(self, s: ServoState, err: int) -> None:
        if not err:
            s.error = 0
            self._clear(s, "servo_error")
            return
        if err == s.error and (s.id, "servo_error") in self._faults:  # reported already
            return
        s.error = err
        why = describe_error(self.protocol, err)
        if self.protocol is Protocol.V2 and err & P2_ALERT:
            try:  # say why: Hardware Error Status (one extra read, only when the alert appears)
                hw = self._read_value(s, "hardware_error_status", attempts=1)
                names = [b.name for b in HardwareErrorBit if hw & b]
                why += f"; Hardware Error Status {hw:#04x} ({'|'.join(names) or 'none'})"
            except BackendError:
                pass
        self._raise(s, "servo_error", f"servo {s.id} ({s.cfg.name}) reports {why}")

    def _check_pair(self, li: int, ji: int, servos: list[ServoState], diff_rad: float) -> None:
        key = (li, ji)
        if diff_rad <= self.options.pair_tolerance_rad:
            self._pair_streak[key] = 0
            for s in servos:
                self._clear(s, "pair_mismatch")
            return
        self._pair_streak[key] = self._pair_streak.get(key, 0) + 1
        if self._pair_streak[key] >= self.options.miss_limit:
            a, b = servos
            self._raise(a, "pair_mismatch", f"servos {a.id} and {b.id} of {a.cfg.name} disagree by "
                                            f"{math.degrees(diff_rad):.1f} deg at the joint (tolerance "
                                            f"{math.degrees(self.options.pair_tolerance_rad):.1f} deg)")

    # -- fault bookkeeping -------------------------------------------------------------------

    def _raise(self, s: ServoState, code: str, message: str) -> None:
        with self._faults_lock:
            self._faults[(s.id, code)] = BackendFault(code, message, s.id, s.cfg.name)

    def _clear(self, s: ServoState, code: str) -> None:
        if (s.id, code) in self._faults:
            with self._faults_lock:
                self._faults.pop((s.id, code), None)

    def _device_lost(self, e: BaseException) -> None:
        if self._port is not None:
            self._port.is_using = False
        self._lost = BackendFault("device_lost", f"{self.device}: {e!r}; no more bus traffic (the servos hold "
                                                 "their last goals if they still have power)")

    def _fault_list(self) -> list[BackendFault]:
        with self._faults_lock:
            active = list(self._faults.values())
        return ([self._lost] if self._lost is not None else []) + active

    @property
    def active_faults(self) -> list[BackendFault]:
        return self._fault_list()

    # -- status ------------------------------------------------------------------------------

    def rotation_ticks(self) -> float:
        """Ticks one full round of the read rotation takes at the budget (estimate)."""
        reads = sum(self._read_cost_s(s.read_cur if self.options.current_every == 1 else s.read_pos) for s in self.servos)
        per_tick = max(self.options.bus_budget_s - self.sync_write_cost_s(), 1e-9)
        return max(1.0, reads / per_tick)

    def describe(self) -> dict:
        return {
            "name": self.name, "device": self.device, "baud": self.baud, "protocol": self.protocol.value,
            "servos": len(self.servos), "ids": [s.id for s in self.servos],
            "models": sorted({s.model.name for s in self.servos}), "reply_timeout_ms": self.reply_timeout_ms,
            "bus_budget_ms": self.options.bus_budget_s * 1e3, "sync_write_ms": self.sync_write_cost_s() * 1e3,
            "read_round_ticks": self.rotation_ticks(), "current_every": self.options.current_every,
            "open": self._opened, "warnings": list(self.warnings),
            "faults": [f.to_dict() for f in self._fault_list()], "stats": dict(self.stats),
        }
