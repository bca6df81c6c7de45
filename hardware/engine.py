"""The bridge's engine: the gait state machine, one control tick at a time.

Over 500 lines: one class whose transitions read each other's state; its parts that stand
alone are modules of their own (below).

Every tick (``rate_hz``, 100 Hz by default) the engine works out the joint goals, makes them
safe and hands them to the backend (:class:`~gaitdeck.hardware.backends.base.Backend`)::

    standing --start--> walking --stop (next cycle boundary)--> stand-down ramp --> standing
                          |  a pushed set is staged and applied at the next cycle boundary,
                          |  ramped over ``ramp_cycles`` (gait.player.Mixture, smoothstep)
                          +--heartbeat lost 0.5 s--> finish the step (next half-cycle) --> stand
    any --estop--> goals leave the gait on the next tick and move to the stand pose at the
                   servos' speed limit ("estop", held until reset)
    any --backend fault / IK failure--> the same motion to stand ("fault", until reset)
    any --fall detected--> "fallen" (goals to stand, until reset)

Safety that holds in every state: each tick the goal moves at most ``max speed x dt`` from
the last goal (the servo's no-load speed at the joint, ``profile.max_joint_speed_rad_s``) and
stays inside the joint limits, so no goal ever jumps; torque is never cut (the bus backends
keep it on). The stabiliser of section 4.4 adds gain x the torso's angular velocity onto
hip / ankle roll and pitch goals while the gait or the stand pose is followed.

Commands (:mod:`.engine_commands`) arrive from other threads through :meth:`Engine.submit`,
are taken at the start of the next tick and, with a ``reply``, answered with what the engine
did. Its ramps are :mod:`.ramp_plan`'s, its watchdog :mod:`.heartbeats`.

Events go to ``on_event`` from the engine thread (applied, refused, standing with its
``cause``, estop, fault, fallen, watchdog; "interrupted": a set being ramped in when a stop came,
not applied but still walked on the next start; "abandoned": a staged set dropped by an estop,
fault or fall).

Late ticks (:mod:`.tick_loop`): after a stall one tick covers the time elapsed; engine time
and a real backend advance by it, the gait phase by at most one nominal tick and each goal by
at most ``max speed / rate``, so no goal jumps and the phases are those the transition check
generates. A simulated robot runs in lockstep instead.

What a pushed set must be checked against is :meth:`Engine.transition_origin` (see
:mod:`.staged_set`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..kinematics.errors import UnreachablePoseError
from ..kinematics.profile import RobotProfile
from .backends.base import Backend, JointCommand, Measurement
from ..gait.player import GAIN_SLICE, CompiledGait, Mixture, hip_y_of, joint_goals
from .engine_commands import (Command, CommandQueue, Disturb, Estop, Reply, Reset, Stage, Start, Stop, Ticket,
                              command_of)
from .heartbeats import Heartbeats
from .ramp_plan import ENTRY_CYCLES, RAMP_CYCLES, STAND_RAMP_CYCLES, Ramp, RampPlan
from .staged_set import StagedSet, TransitionOrigin
from .telemetry_ring import TelemetryRing
from .telemetry_sample import TelemetrySample
from .tick_loop import TickLoop

STATES = ("starting", "standing", "walking", "estop", "fault", "fallen", "closed")
#: the status' reason once a stand-down ended, by its cause (the "standing" event's ``cause``)
STOOD_DOWN = {"stop": "stood down after a stop", "watchdog": "stood down: heartbeat lost (watchdog)"}


@dataclass(frozen=True)
class EngineConfig:
    """Timing and safety settings of the engine (SI units)."""

    rate_hz: float = 100.0
    ramp_cycles: float = RAMP_CYCLES  # a new set is blended in over this many cycles
    stand_ramp_cycles: float = STAND_RAMP_CYCLES  # stand-down after stop / watchdog: one step
    entry_cycles: float = ENTRY_CYCLES  # starting from stand: the sway alone is blended in first, feet flat
    heartbeat_timeout_s: float = 0.5
    #: a heartbeat reader (the bridge's network loop) silent this long is gone, not stalled:
    #: the watchdog trips even though it never saw the reader run past the deadline [s]
    reader_stall_limit_s: float = 2.0
    #: a simulated robot catches up this far behind real time; a stall beyond it is given up [s]
    lockstep_catchup_s: float = 0.5
    #: the final clamp allows this fraction of the servo's no-load speed per tick
    speed_limit_fraction: float = 1.0
    telemetry_buffer: int = 4096
    #: the SCHED_FIFO priority the engine's own process asks for (0: none; see realtime)
    rt_priority: int = 50

    @property
    def dt_s(self) -> float:
        return 1.0 / self.rate_hz


class Engine:
    """The gait state machine over one backend. Drive it with :meth:`run` (a real-time
    loop in its own thread, absolute deadlines) or :meth:`tick` (tests, simulated time)."""

    def __init__(self, backend: Backend, profile: RobotProfile, initial: StagedSet, config: EngineConfig | None = None,
                 on_event: Callable[[dict], None] | None = None, clock: Callable[[], float] = time.monotonic,
                 beats=None):
        self.backend = backend
        self.profile = profile
        self.config = config or EngineConfig()
        self._plan = RampPlan.of(self.config)
        self.on_event = on_event or (lambda event: None)
        self.clock = clock
        self._hip_y = hip_y_of(profile)
        self._vmax = np.broadcast_to(profile.max_joint_speed_rad_s * self.config.speed_limit_fraction, (2, 6)).copy()
        self._qmin = np.broadcast_to(profile.joint_min_rad, (2, 6))
        self._qmax = np.broadcast_to(profile.joint_max_rad, (2, 6))
        self._commands = CommandQueue()
        self._handlers: dict[type, Callable] = {Start: self._start, Stop: self._stop, Estop: self._estop,
                                                Reset: self._reset, Stage: self._stage, Disturb: self._disturb}

        self.state = "starting"
        self.reason = ""
        self.phase = 0.0  # [cycles] of the running gait
        self.tick_index = 0
        self.time_s = 0.0  # engine time: the real time of the ticks, stalls included [s]
        stand = initial.stand
        self.stand = stand  # the stand pose the robot holds / returns to
        self.mix = Mixture.single(stand)
        self.ramp: Ramp | None = None
        self.staged: StagedSet | None = None
        self.walk: StagedSet | None = None  # the set walked (or to walk on start)
        self.applied_version: str | None = None
        self.stop_request: str | None = None  # "stop" (cycle boundary) or "watchdog" (half cycle)
        #: the last staged set dropped before it walked ({"version", "reason"}), for a start's refusal
        self.abandoned: dict | None = None
        self.faults: list[dict] = []
        #: ``beats``: a shared array when the heartbeats are read in another process
        self.heartbeats = Heartbeats(clock, self.config.heartbeat_timeout_s, self.config.reader_stall_limit_s, beats)
        self.goal = self._stand_goal(stand)
        self.measurement: Measurement | None = None
        self.rate_limited_ticks = 0
        self._telemetry = TelemetryRing(self.config.telemetry_buffer)
        self.loop = TickLoop(self.config.dt_s, self.config.lockstep_catchup_s)

    # ------------------------------------------------------------------ commands (any thread)
    def submit(self, command: Command | str, ticket: Ticket | None = None, **args) -> None:
        """Queue a command for the next tick (:mod:`.engine_commands`): a typed one, or its
        wire name with its fields (``submit("stage", staged=..., reply=...)``). ``ticket``: a
        :class:`Ticket`, so it is not carried out once its sender cancelled it."""
        if isinstance(command, str):
            command = command_of(command, **args)
        elif args:
            raise TypeError(f"a typed command takes no fields beside it: {sorted(args)}")
        self._commands.put(command, ticket)

    def new_ticket(self) -> Ticket:
        return Ticket()

    @property
    def last_heartbeat(self) -> float:
        return self.heartbeats.last

    def heartbeat(self) -> None:
        self.heartbeats.beat()

    def reader_ran(self) -> None:
        """The heartbeat reader (the bridge's server loop) ran (see :meth:`Heartbeats.reader_ran`)."""
        self.heartbeats.reader_ran()

    def reader_gone(self) -> None:
        """The heartbeat reader will not run again (its process ended): the watchdog trips."""
        self.heartbeats.reader_gone()

    # telemetry and loop statistics, read by other threads
    @property
    def telemetry(self):
        return self._telemetry.samples

    @property
    def telemetry_seq(self) -> int:
        return self._telemetry.seq

    @property
    def missed_ticks(self) -> int:
        return self.loop.missed_ticks

    @property
    def lateness_s(self):
        return self.loop.lateness_s

    @property
    def sim_lag_s(self) -> float:
        return self.loop.sim_lag_s

    @property
    def sim_given_up_s(self) -> float:
        return self.loop.sim_given_up_s

    # ------------------------------------------------------------------ the tick
    def open(self) -> Measurement:
        self.measurement = self.backend.open(self.goal.copy())
        self.state = "standing"
        self._event("standing", reason="opened", cause="opened")
        return self.measurement

    def tick(self, dt_s: float | None = None, late_s: float = 0.0) -> None:
        """One control tick. ``dt_s`` [s] is the real time since the last tick (default 1 / rate;
        more after a stall): engine time and the backend advance by it, the gait phase and the
        goal clamp by at most one nominal tick (see the module doc)."""
        t_start = time.perf_counter()
        elapsed = self.config.dt_s if dt_s is None else float(dt_s)
        dt = min(elapsed, self.config.dt_s)  # a stall slows the gait, never makes it skip
        self.tick_index += 1
        self.time_s += elapsed
        self._take_commands()
        if self.state == "walking" and self.stop_request is None and self.heartbeats.lost():
            self.stop_request = "watchdog"
            self.reason = (f"watchdog: no heartbeat for {self.config.heartbeat_timeout_s:g} s: finishing the step, "
                           "then standing")
            self._event("watchdog", reason=self.reason[len("watchdog: "):],
                        silent_s=self.heartbeats.silent_s())

        desired, torque = self._desired(dt)
        if desired is not None and self.state in ("walking", "standing") and self.measurement is not None \
                and self.measurement.gyro_rad_s is not None:
            desired = desired + self._stabiliser(self.measurement.gyro_rad_s)
        if desired is None:  # estop / fault / fallen: to the stand pose at the speed limit
            desired = self._stand_goal(self.stand)
        step = np.clip(desired - self.goal, -self._vmax * dt, self._vmax * dt)
        if self.state == "walking" and np.any(np.abs(desired - self.goal) > self._vmax * dt + 1e-12):
            self.rate_limited_ticks += 1
        goal = np.clip(self.goal + step, self._qmin, self._qmax)
        self.goal = goal
        m = self.backend.step(JointCommand(goal.copy(), torque), elapsed)
        self.measurement = m
        if m.faults and self.state not in ("fault", "closed"):
            self.faults = [f.to_dict() for f in m.faults]
            self._safe_stop("fault", "; ".join(f"{f.code}: {f.message}" for f in m.faults))
        if m.fallen and self.state not in ("fallen", "fault", "closed"):
            self._safe_stop("fallen", "the robot fell (torso tilt or height past the threshold)")
        self._record(m, late_s, time.perf_counter() - t_start)

    def _desired(self, dt: float) -> tuple[np.ndarray | None, np.ndarray | None]:
        if self.state == "standing":
            return self._stand_goal(self.stand), self.stand.torque_at(0.0)
        if self.state != "walking":
            return None, None
        old = self.phase
        ramp = self.ramp
        new = old + self.mix.frequency_hz * dt if ramp is None else ramp.next_phase(old, dt)
        self._boundaries(old, new)
        self.phase = new
        mix = self._effective_mix(new)
        if self.ramp is not None and self.ramp.weight(new) >= 1.0:
            self._finish_ramp()
            mix = self.mix
            if self.state != "walking":
                return self._stand_goal(self.stand), None
        try:
            q, _ = joint_goals(self.profile, self._hip_y, mix.parts, np.array([mix.weights]), np.array([new]))
        except UnreachablePoseError as e:
            self.faults = [{"code": "ik", "message": str(e), "servo_id": None, "joint": None}]
            self._safe_stop("fault", f"the gait left the leg's reach: {e}")
            return None, None
        return q[:, 0], mix.dominant.torque_at(new)

    def _boundaries(self, old: float, new: float) -> None:
        """Act on the cycle (and half-cycle) boundaries crossed in (old, new]."""
        standing_down = self.ramp is not None and self.ramp.kind == "stand"
        # Stopping wins over a set being blended in: a stand-down may start mid-ramp, from
        # whatever blend the robot is walking at that boundary.
        stand_at = None
        if self.stop_request == "watchdog" and math.floor(2 * new) > math.floor(2 * old):
            stand_at = math.floor(2 * new) / 2  # the end of the step under way
        elif self.stop_request == "stop" and math.floor(new) > math.floor(old):
            stand_at = float(math.floor(new))  # the end of the cycle under way
        if stand_at is not None and not standing_down:
            if self.ramp is not None and self.walk is not None:
                # self.walk is the set being ramped in (entry or apply): it stays the walk set
                self._event("interrupted", version=self.walk.gait.version, ramp=self.ramp.kind,
                            reason="a stop came during its ramp: not applied; it is still the set that walks "
                                   "on the next start")
            self.ramp = self._plan.stand_down(self._effective_mix(stand_at), self.stand_of_current(), stand_at)
            return
        if self.ramp is None and self.staged is not None and self.stop_request is None \
                and math.floor(new) > math.floor(old):
            b = float(math.floor(new))
            staged, self.staged = self.staged, None
            self.walk = staged
            self.ramp = self._plan.apply(self._effective_mix(b), staged.gait, b)
            self._event("applying", version=staged.gait.version, at_phase=b, ramp_cycles=self.config.ramp_cycles)

    def stand_of_current(self) -> CompiledGait:
        """The stand pose to return to: that of the set being walked."""
        return self.walk.stand if self.walk is not None else self.stand

    def _finish_ramp(self) -> None:
        ramp, self.ramp = self.ramp, None
        self.mix = Mixture.single(ramp.target)
        if ramp.then is not None:  # the entry: swaying with both feet down, now blend the steps in
            self.ramp = ramp.then
            self._event("applying", version=ramp.then.target.version, at_phase=ramp.then.start_phase,
                        ramp_cycles=ramp.then.length_cycles)
            return
        if ramp.kind == "apply":
            self.applied_version = ramp.target.version
            self._event("applied", version=ramp.target.version, phase=self.phase)
        else:
            self.stand = ramp.target
            cause = self.stop_request or "stop"
            self.stop_request = None
            self.state = "standing"
            self.phase = 0.0
            self.reason = STOOD_DOWN[cause]
            self._event("standing", reason="heartbeat lost" if cause == "watchdog" else "stopped", cause=cause)

    def _effective_mix(self, phase: float) -> Mixture:
        # read once: other threads call this (effective_mixture) while the engine ticks
        ramp = self.ramp
        return self.mix if ramp is None else ramp.mix_at(phase)

    def _stand_goal(self, stand: CompiledGait) -> np.ndarray:
        q, _ = joint_goals(self.profile, self._hip_y, (stand,), np.ones((1, 1)), np.zeros(1))
        return q[:, 0]

    def _stabiliser(self, gyro: np.ndarray) -> np.ndarray:
        """Section 4.4 / Fig. 4.12: D feedback of the torso rate onto the joint goals."""
        gains = self._effective_mix(self.phase).scalars()[GAIN_SLICE]
        if not np.any(gains):
            return np.zeros((2, 6))
        from .stabiliser import StabiliserGains, stabiliser_offsets

        return stabiliser_offsets(np.asarray(gyro, dtype=float), StabiliserGains(*map(float, gains)))

    def _safe_stop(self, state: str, reason: str) -> None:
        self.state = state
        self.reason = reason
        ramp, self.ramp = self.ramp, None
        if ramp is not None and ramp.kind != "stand" and self.walk is not None:
            self._event("interrupted", version=self.walk.gait.version, ramp=ramp.kind,
                        reason=f"the {state} came during its ramp: not applied; it is still the set that walks "
                               "on the next start")
        self.stop_request = None
        dropped, self.staged = self.staged, None
        if dropped is not None:
            self._abandon(dropped.gait.version, f"dropped by the {state}: push it again")
        stand = self.stand_of_current()
        if stand is not self.stand:
            try:
                self._stand_goal(stand)
                self.stand = stand
            except UnreachablePoseError:
                pass  # a set that was never validated: back to the stand pose held before it
        self._event(state, reason=reason, faults=self.faults if state == "fault" else [])

    # ------------------------------------------------------------------ commands, taken per tick
    def _take_commands(self) -> None:
        for command in self._commands.take():
            self._handlers[type(command)](command)

    def _abandon(self, version: str, reason: str) -> None:
        self.abandoned = {"version": version, "reason": reason}
        self._event("abandoned", version=version, reason=reason)

    def _refuse(self, command: str, reasons: list[str], reply: Reply | None) -> None:
        """A command the engine does not carry out in its state: an event for every client, and
        the answer to the one that sent it."""
        self._event("refused", command=command, reasons=reasons)
        if reply is not None:
            reply(False, reasons, self.state)

    def _stage(self, command: Stage) -> None:
        """Stage ``command.staged`` for the next cycle boundary (or the next start).
        ``reply(staged?, reasons, applies)`` is called from the engine thread with the outcome,
        so the bridge answers a push with what the engine did, not with what the check said
        before."""
        staged, reply = command.staged, command.reply
        reasons: list[str] = []
        if self.state in ("estop", "fault", "fallen"):
            reasons = [f"the robot is in {self.state}: reset first"]
        elif staged.origin is not None:
            now = self.transition_origin(with_phase=False)
            if not staged.origin.covers(now):
                reasons = [f"the robot's motion changed while the set was validated: it was checked from "
                           f"{staged.origin.describe()}, the robot is now {now.describe()}; push it again"]
        if reasons:
            self._event("refused", version=staged.gait.version, reasons=reasons)
            if reply is not None:
                reply(False, reasons, "")
            return
        self.staged = staged
        self.abandoned = None
        soon = self.state == "walking" and self.stop_request is None  # a stopping robot stands first
        applies = "at the next cycle boundary" if soon else "on start"
        self._event("staged", version=staged.gait.version, applies=applies)
        if reply is not None:
            reply(True, [], applies)

    def start_refusal(self) -> list[str]:
        """Why a start now would be refused ([]: it would walk, or walks already)."""
        state = self.state
        if state == "walking":
            return ["the robot is stopping (finishing the cycle, then standing): start again once it stands"] \
                if self.stop_request is not None else []
        if state in ("estop", "fault", "fallen"):
            return [f"the robot is in {state}" + (f" ({self.reason})" if self.reason else "") + ": reset first"]
        if state != "standing":
            return [f"cannot start while {state}"]
        if self.staged is None and self.walk is None:
            if self.abandoned is not None:
                return [f"nothing to walk: {self.abandoned['version']} was {self.abandoned['reason']}"]
            return ["no parameter set pushed yet: push one first"]
        return []

    def _start(self, command: Start) -> None:
        reply = command.reply
        reasons = self.start_refusal()
        if reasons:
            self._refuse("start", reasons, reply)
            return
        if self.state == "walking":  # walking already: a set pushed meanwhile applies at the next boundary
            if reply is not None:
                reply(True, [], "walking already")
            return
        chosen = self.staged if self.staged is not None else self.walk
        self.staged = None
        self.walk = chosen
        target = chosen.gait
        self.state = "walking"
        self.reason = ""
        self.phase = 0.0
        self.heartbeat()
        self.mix = Mixture.single(self.stand)
        self.ramp = self._plan.start(self.stand, chosen.sway, target)
        if self.ramp.kind == "entry":
            self._event("walking", version=target.version, entry_cycles=self.ramp.length_cycles)
        else:
            self._event("walking", version=target.version)
            self._event("applying", version=target.version, at_phase=0.0, ramp_cycles=self.config.ramp_cycles)
        if reply is not None:
            reply(True, [], f"walking {target.version}")

    def _stop(self, command: Stop) -> None:
        reply = command.reply
        if self.state == "walking" and self.stop_request is None:
            self.stop_request = "stop"
            self.reason = "stop: finishing the cycle, then standing"
            self._event("stopping", reason=self.reason)
            detail = "stopping: finishing the cycle, then standing"
        elif self.state == "walking":
            detail = "stopping already"
        else:
            detail = f"not walking ({self.state}): nothing to stop"
        if reply is not None:
            reply(True, [], detail)

    def _estop(self, command: Estop) -> None:
        if self.state == "closed":
            return
        self.faults = []
        self._safe_stop("estop", "e-stop: goals move to the stand pose at the servos' speed limit")

    def _reset(self, command: Reset) -> None:
        reply = command.reply
        if self.state not in ("estop", "fault", "fallen"):
            if reply is not None:
                reply(True, [], f"nothing to reset ({self.state})")
            return
        if self.state == "fallen" and self.backend.simulated_time:
            self.measurement = self.backend.open(self._stand_goal(self.stand))
            self.goal = self._stand_goal(self.stand)
        was = self.state
        self.state = "standing"
        self.reason = ""
        self.faults = []
        self.phase = 0.0
        self.mix = Mixture.single(self.stand)
        self._event("standing", reason="reset", cause="reset")
        if reply is not None:
            reply(True, [], f"standing (reset from {was})")

    def _disturb(self, command: Disturb) -> None:
        impulse_n_s = command.impulse_n_s
        try:
            self.backend.push(np.asarray(impulse_n_s, dtype=float))
        except Exception as e:  # noqa: BLE001 - reported, never fatal
            self._event("refused", command="disturb", reasons=[str(e)])
            return
        self._event("disturbed", impulse_n_s=list(map(float, impulse_n_s)))

    # ------------------------------------------------------------------ telemetry
    def _event(self, kind: str, **data) -> None:
        self.on_event({"event": kind, "time_s": self.time_s, "tick": self.tick_index, "state": self.state, **data})

    def _record(self, m: Measurement, late_s: float, compute_s: float) -> None:
        ramp = self.ramp
        sample = TelemetrySample(
            t=self.time_s, tick=self.tick_index, state=self.state, phase=self.phase,
            applied_version=self.applied_version, ramp=None if ramp is None else ramp.describe(self.phase),
            goal_rad=self.goal, measured_rad=m.position_rad, current_a=m.current_a, gyro_rad_s=m.gyro_rad_s,
            accel_m_s2=m.accel_m_s2, torso_quat_wxyz=m.torso_quat_wxyz, torso_position_m=m.torso_position_m,
            cop_m=m.cop_m, foot_force_n=m.foot_force_n, fallen=bool(m.fallen), late_ms=late_s * 1e3,
            compute_ms=compute_s * 1e3)
        self._telemetry.add(sample.to_dict())

    def samples_since(self, seq: int, timeout_s: float = 0.0) -> list[dict]:
        """Telemetry samples after ``seq`` (waits up to ``timeout_s`` for one)."""
        return self._telemetry.since(seq, timeout_s)

    def loop_stats(self, ticks: int = 1000) -> dict:
        """Lateness of the last ``ticks`` ticks [ms], with the counts of ticks run and missed."""
        return self.loop.stats(ticks, self.tick_index)

    def status(self) -> dict:
        # called from other threads: each attribute the engine may set to None is read once
        staged, walk, ramp, phase = self.staged, self.walk, self.ramp, self.phase
        return {
            # phase: where in the gait cycle [0, 1); cycles: cycles walked since the start
            "state": self.state, "reason": self.reason, "phase": phase % 1.0, "cycles": phase, "time_s": self.time_s,
            "applied_version": self.applied_version,
            "staged_version": None if staged is None else staged.gait.version,
            "walking_version": None if walk is None else walk.gait.version,
            "ramp": None if ramp is None else ramp.describe(phase),
            "stop_request": self.stop_request, "faults": list(self.faults),
            "rate_hz": self.config.rate_hz, "missed_ticks": self.missed_ticks,
            "rate_limited_ticks": self.rate_limited_ticks, "backend": self.backend.describe(),
        }

    def effective_mixture(self) -> Mixture:
        return self._effective_mix(self.phase)

    def transition_origin(self, with_phase: bool = True) -> TransitionOrigin:
        """Where the ramp into a set staged now would start (see :class:`TransitionOrigin`).

        Safe to call from other threads (each attribute read once; the answer may be a tick
        old). While walking, the boundary is found by playing the ramp under way forward at
        the nominal rate, exactly as the ticks will (``with_phase=False`` skips that: the
        blend at the boundary does not depend on it)."""
        state, stop, ramp, walk, mix, phase = \
            self.state, self.stop_request, self.ramp, self.walk, self.mix, self.phase
        if state != "walking":
            return TransitionOrigin(None, 0.0, self.stand)
        stand = walk.stand if walk is not None else self.stand  # stand_of_current
        if stop is not None or (ramp is not None and ramp.kind == "stand"):
            return TransitionOrigin(None, 0.0, stand)
        if ramp is None:
            return TransitionOrigin(mix, float(math.floor(phase) + 1), stand)
        # a staged set starts only once no ramp is under way: at the first boundary a tick
        # crosses after the tick that ends the ramp (an entry is followed by its apply ramp)
        walking = Mixture.single(ramp.last.target)
        if not with_phase:  # only the set it ends on
            return TransitionOrigin(walking, float("nan"), stand)
        end = ramp.end_tick_phase(phase, self.config.dt_s)
        return TransitionOrigin(walking, float(math.floor(end) + 1), stand)

    # ------------------------------------------------------------------ the real-time loop
    def start_loop(self) -> None:
        """Open the backend and run the loop in its own thread (absolute deadlines)."""
        if self.state == "starting":
            self.open()
        self.loop.start(self.tick, self._loop_error, lockstep=bool(self.backend.simulated_time))

    def stop_loop(self, release: bool = False) -> None:
        self.loop.stop()
        self.state = "closed"
        self.backend.close(release=release)

    def _loop_error(self, e: Exception) -> None:
        """A tick raised: a fault, never a silent end of the loop."""
        self.faults = [{"code": "engine", "message": repr(e), "servo_id": None, "joint": None}]
        if self.state not in ("fault", "closed"):
            self._safe_stop("fault", f"engine error: {e!r}")


__all__ = ["STATES", "STOOD_DOWN", "EngineConfig", "Engine", "StagedSet", "TransitionOrigin", "Ticket", "Ramp",
           "RampPlan"]
