"""The emulated bus: a :class:`~gaitdeck.hardware.dynamixel.emulator.ServoChain` on a pty, driven by the
very same :class:`~gaitdeck.hardware.backends.dynamixel.DynamixelBackend` as a real robot.

The chain is built from the profile's servo map (IDs, models, protocol, baud rate) at the
profile's supply voltage (so the emulated servos' speed and stall torque are the ones the
analysis assumes), its servos powered up at the stand pose by default (a robot standing on its
feet; ``start_at_stand=False`` makes ``open`` drive them there at the stand speed).

Loads: ``JointCommand.torque_nm`` (the analysis's joint torque) becomes each servo's load,
``direction * torque / (gear_ratio * servos)``, so the sensed current follows the computed
torque. A load update is one round trip to the emulator process (~0.3 ms measured here), so it
is sent every ``load_every`` ticks (and only when a torque changed by more than
``load_tolerance_nm``).

The reply timeout defaults to 10 ms instead of the SDK's 34 ms (there is no USB latency timer
on a pty; a longer stall of the host is a lost read, which the bus backend tolerates).

``manual_clock=True`` runs the chain on simulated time: every ``step`` first advances it by
``dt_s`` (``simulated_time`` is True, so the engine may run faster than real time); motion
is then exact, for tests. The chain is :attr:`ServoSimBackend.chain`, for fault injection.
"""

from __future__ import annotations

import numpy as np

from ...kinematics.profile import RobotProfile, default_profile
from ..dynamixel.models import get_model
from ..dynamixel.emulator import ChainStateError, ServoChain, ServoSimError, ServoSpec
from .base import Backend, BackendError, JointCommand, Measurement
from .bus_options import BusOptions
from .dynamixel import DynamixelBackend

__all__ = ["ServoSimBackend"]


class ServoSimBackend(Backend):
    """An emulated Dynamixel chain behind the real bus backend.

    profile: robot profile with a servo map (default: CHARLI-2).
    emulate_wire_time: hold replies back by their time on the wire at the baud rate.
    isolation: "process" (default: the emulator does not compete with the SDK for the GIL) or "thread".
    manual_clock: simulated time, advanced by each step's ``dt_s``.
    start_at_stand: power the servos up at the stand pose given to ``open``.
    load_every, load_tolerance_nm: how often, and past what change, loads are forwarded.
    bus_options: the :class:`~gaitdeck.hardware.backends.bus_options.BusOptions` fields (bus_budget_s,
        miss_limit, reply_timeout_ms, ...).
    """

    name = "servo-sim"

    def __init__(self, profile: RobotProfile | None = None, *, emulate_wire_time: bool = False,
                 isolation: str = "process", manual_clock: bool = False, start_at_stand: bool = True,
                 load_every: int = 4, load_tolerance_nm: float = 0.01, seed: int = 0, **bus_options):
        self.profile = profile or default_profile()
        if self.profile.servo_map is None:
            raise BackendError(f"profile {self.profile.name!r} has no servo_map to build the emulated chain from")
        if load_every < 1:
            raise BackendError(f"load_every: {load_every} must be >= 1")
        self.emulate_wire_time = emulate_wire_time
        self.isolation = isolation
        self.manual_clock = manual_clock
        self.simulated_time = manual_clock
        self.start_at_stand = start_at_stand
        self.load_every = int(load_every)
        self.load_tolerance_nm = float(load_tolerance_nm)
        self.seed = seed
        # the protocol's wait for a status packet: due after Return Delay Time (0 here) and its wire
        # time (0.28 ms for the 28-byte position + current reply at 1 Mbps); a pty has no USB latency
        # timer to add. 10 ms is one 100 Hz tick: a later reply could not serve its tick anyway and
        # counts as a lost read (tolerated), instead of 34 ms of the tick (p99 step 97 -> 14 ms)
        self.bus_options = BusOptions.of({"reply_timeout_ms": 10.0}, **bus_options)
        self.time_s = 0.0  # simulated time (manual clock)
        self.chain: ServoChain | None = None
        self.bus: DynamixelBackend | None = None
        self._ticks = 0
        self._loads_sent: dict[int, float] = {}
        self.load_updates = 0

    # -- life cycle --------------------------------------------------------------------------

    def open(self, stand_rad: np.ndarray) -> Measurement:
        stand = np.asarray(stand_rad, dtype=float)
        if stand.shape != (2, 6) or not np.all(np.isfinite(stand)):
            raise BackendError(f"stand_rad: need a finite (2, 6) array, got shape {stand.shape}")
        self._stop_chain()
        smap = self.profile.servo_map
        specs = []
        for s in smap.servos:
            model = get_model(s.model)
            ticks = None
            if self.start_at_stand:
                servo_rad = s.servo_rad(stand[s.leg_index, s.joint_index])
                ticks = model.rad_to_ticks(servo_rad)
            specs.append(ServoSpec(s.id, model.name, ticks))
        try:
            self.chain = ServoChain(specs, protocol=smap.protocol, baud_rate=smap.baud_rate,
                                    emulate_wire_time=self.emulate_wire_time, isolation=self.isolation,
                                    manual_clock=self.manual_clock, seed=self.seed,
                                    voltage_v=self.profile.supply_voltage_v).start()
        except (ServoSimError, ValueError, OSError) as e:
            raise BackendError(f"cannot start the emulated servo chain: {e}") from e
        timing = {"clock": lambda: self.time_s, "sleep": self._advance} if self.manual_clock else {}
        self.bus = DynamixelBackend(self.profile, self.chain.device_path, self.bus_options, **timing)
        self._ticks = 0
        self._loads_sent = {}
        try:
            return self.bus.open(stand)
        except BaseException:
            self._stop_chain()
            raise

    def close(self, release: bool = False) -> None:
        if self.bus is not None:
            self.bus.close(release=release)
        self._stop_chain()

    def _stop_chain(self) -> None:
        if self.chain is not None:
            self.chain.stop()
            self.chain = None

    def _advance(self, dt_s: float) -> None:
        self.chain.advance(dt_s)
        self.time_s += dt_s

    # -- the tick ----------------------------------------------------------------------------

    def step(self, cmd: JointCommand, dt_s: float) -> Measurement:
        if self.bus is None:
            raise BackendError("step() before open()")
        try:
            if self.manual_clock:
                self._advance(dt_s)
            if cmd.torque_nm is not None and self._ticks % self.load_every == 0:
                self._forward_loads(np.asarray(cmd.torque_nm, dtype=float))
        except (ChainStateError, OSError, EOFError):
            pass  # the emulator is gone: the bus sees it as a vanished device and reports it
        self._ticks += 1
        return self.bus.step(cmd, dt_s)

    def _forward_loads(self, torque_nm: np.ndarray) -> None:
        """Joint torques [N m] -> servo loads, each servo its share through the gear, in its sense."""
        if torque_nm.shape != (2, 6):
            raise ValueError(f"torque_nm: need shape (2, 6), got {torque_nm.shape}")
        loads = {}
        for a in self.profile.servo_map.servos:
            tau = torque_nm[a.leg_index, a.joint_index]
            if not np.isfinite(tau):
                continue
            n = self.profile.actuators[a.joint_index].servos
            load = a.direction * float(tau) / (a.gear_ratio * n)
            if abs(load - self._loads_sent.get(a.id, 0.0)) > self.load_tolerance_nm:
                loads[a.id] = load
        if loads:
            self.chain.set_loads(loads)
            self._loads_sent.update(loads)
            self.load_updates += 1

    # -- status ------------------------------------------------------------------------------

    def describe(self) -> dict:
        out = self.bus.describe() if self.bus is not None else {}
        out.update({"name": self.name, "emulate_wire_time": self.emulate_wire_time,
                    "manual_clock": self.manual_clock, "load_every": self.load_every,
                    "chain_running": self.chain is not None and self.chain.running})
        return out
