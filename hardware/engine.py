"""The bridge's engine: the gait state machine, one control tick at a time, and its loop.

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

Commands arrive from other threads through :meth:`Engine.submit` and are taken at the start
of the next tick, so "from the next control tick" is literal. A command submitted with
``reply=`` is answered from the engine thread with what the engine did (``reply(done,
reasons, detail)``), so the bridge can answer its client with the engine's decision; one
submitted with a :class:`Ticket` is carried out only if the engine takes the ticket before
its sender cancels it (the bridge gave up waiting and told its client so): never both.

Events (applied, refused, standing, estop, fault, fallen, watchdog, interrupted, abandoned)
go to ``on_event`` from the engine thread; "standing" carries its ``cause`` (opened, stop,
watchdog, reset). "interrupted": a stop (or estop, fault, fall) came while a set was being
ramped in; it was not applied, but it is still the set that walks on the next start.
"abandoned": a staged set was dropped (estop, fault, fall) and will not walk unless pushed
again.

Late ticks. The loop keeps absolute deadlines; after a stall it runs one tick for the whole
time elapsed (the ticks skipped are counted in ``missed_ticks``). On a real robot that tick
advances engine time and the backend by the real elapsed time (the robot has moved on
anyway), but the gait phase by at most one nominal tick (f / rate) and each goal by at most
``max speed / rate``: through a stall the gait slows down rather than skips ahead, so no goal
jumps and the phase sequence is the one the transition check (safety.ramp_goals) generates.
A simulated robot (``backend.simulated_time``, the physics backend) runs in lockstep instead:
every tick is exactly one nominal dt of simulated time, never one long step with the gait held,
so the same push gives the same walk on a loaded machine as on an idle one. After a late
wake-up the ticks it owes run back to back until the simulation is back on real time; only
what lies more than ``lockstep_catchup_s`` behind is given up (the deadlines are moved on, the
ticks counted in ``missed_ticks``). ``sim_lag_s`` is how far the simulation is behind real
time: what was given up plus the lateness of the latest tick. Without the catch-up every
scheduler delay of a loaded machine (10-50 ms, many a second) added up for good.

What a pushed set must be checked against is :meth:`Engine.transition_origin`: the blend at
the cycle boundary where its ramp would start (after any ramp under way), and the stand pose
a start would begin from. A set validated against an origin carries it, and the engine
refuses to stage it if its motion has changed since (another set started ramping in, the
robot started walking) rather than play a ramp nobody checked.
"""

from __future__ import annotations

import itertools
import math
import queue
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..gait.params import GaitParams
from ..kinematics.errors import UnreachablePoseError
from ..kinematics.profile import RobotProfile
from .backends.base import Backend, JointCommand, Measurement
from ..gait.player import GAIN_SLICE, CompiledGait, Mixture, hip_y_of, joint_goals, stand_params, sway_params
from .ramp_plan import ENTRY_CYCLES, RAMP_CYCLES, STAND_RAMP_CYCLES, Ramp, RampPlan

STATES = ("starting", "standing", "walking", "estop", "fault", "fallen", "closed")
#: the status' reason once a stand-down ended, by its cause (the "standing" event's ``cause``)
STOOD_DOWN = {"stop": "stood down after a stop", "watchdog": "stood down: heartbeat lost (watchdog)"}


class Ticket:
    """A submitted command's claim: taken by the engine or cancelled by its sender, whichever
    comes first (under a lock, so a command answered "not taken" is never carried out)."""

    def __init__(self):
        self._lock = threading.Lock()
        self.state = "pending"

    def _settle(self, to: str) -> bool:
        with self._lock:
            if self.state == "pending":
                self.state = to
            return self.state == to

    def take(self) -> bool:
        return self._settle("taken")

    def cancel(self) -> bool:
        return self._settle("cancelled")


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


@dataclass(frozen=True)
class TransitionOrigin:
    """Where the ramp into a set staged now would start: what the transition check validates.

    ``walking``: the blend the robot walks at ``phase`` [cycles], the first cycle boundary at
    which a staged set would start its ramp (a staged set waits for any ramp under way to end);
    it is always one set (Mixture.single). None if the set can only apply on start (standing,
    stopping). ``stand``: the stand pose a start would begin from: the one held now, or, while
    walking, the one a stop before that boundary returns to (the set then applies on start).
    """

    walking: Mixture | None
    phase: float
    stand: CompiledGait

    def covers(self, now: "TransitionOrigin") -> bool:
        """True if every start ``now`` allows was one of this origin's (gaits by their ``key``:
        an origin may have crossed a process boundary as a copy)."""
        walk_ok = now.walking is None or (self.walking is not None and
                                          [p.key for p in now.walking.parts] == [p.key for p in self.walking.parts])
        return walk_ok and now.stand.key == self.stand.key

    def describe(self) -> str:
        if self.walking is None:
            return f"standing in {self.stand.version}"
        return f"walking {'+'.join(p.version for p in self.walking.parts)}"


@dataclass
class StagedSet:
    """A validated set ready to walk: the compiled gait, its stand pose and its entry sway
    (:func:`gait.player.sway_params`, played first when starting from stand), each with the
    torque the analysis predicts over its cycle (``CompiledGait.torque_nm``), and the origin
    it was validated against (None: not checked against the engine's state)."""

    gait: CompiledGait
    stand: CompiledGait
    sway: CompiledGait | None = None
    origin: TransitionOrigin | None = None

    def __post_init__(self):
        if self.sway is None:
            self.sway = CompiledGait.of(sway_params(self.gait.params), f"sway:{self.gait.version}")

    @classmethod
    def of(cls, params: GaitParams, version: str, torque_nm=None, stand_torque_nm=None, sway_torque_nm=None,
           origin: TransitionOrigin | None = None) -> "StagedSet":
        return cls(CompiledGait.of(params, version, torque_nm),
                   CompiledGait.of(stand_params(params), f"stand:{version}", stand_torque_nm),
                   CompiledGait.of(sway_params(params), f"sway:{version}", sway_torque_nm), origin)

    @property
    def torque_nm(self) -> np.ndarray | None:
        return self.gait.torque_nm

    @property
    def stand_torque_nm(self) -> np.ndarray | None:
        return self.stand.torque_nm

    @property
    def sway_torque_nm(self) -> np.ndarray | None:
        return self.sway.torque_nm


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
        self._commands: queue.SimpleQueue = queue.SimpleQueue()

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
        #: [last heartbeat, the reader's last run but one, its last run] on ``clock`` [s] (NaN:
        #: not yet); a shared array when the heartbeats are read in another process
        self._beats = beats if beats is not None else [0.0, math.nan, math.nan]
        self._beats[0] = clock()
        self.goal = self._stand_goal(stand)
        self.measurement: Measurement | None = None
        self.rate_limited_ticks = 0
        self.telemetry: deque = deque(maxlen=self.config.telemetry_buffer)
        self.telemetry_seq = 0
        self._telemetry_cv = threading.Condition()
        self.lateness_s: deque = deque(maxlen=200_000)
        self.missed_ticks = 0
        self.sim_lag_s = 0.0  # simulated robot: how far the simulation is behind real time [s]
        self.sim_given_up_s = 0.0  # simulated robot: the part of the lag given up for good [s]
        self._running = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()  # guards the state snapshot read by other threads

    # ------------------------------------------------------------------ commands (any thread)
    def submit(self, kind: str, **args) -> None:
        """Queue a command for the next tick: start, stop, estop, reset, stage, disturb. start,
        stop, reset and stage take ``reply=`` (answered from the engine thread); any takes
        ``ticket=`` (a :class:`Ticket`: not carried out once its sender cancelled it)."""
        self._commands.put((kind, args))

    def new_ticket(self) -> Ticket:
        return Ticket()

    @property
    def last_heartbeat(self) -> float:
        return self._beats[0]

    def heartbeat(self) -> None:
        self._beats[0] = self.clock()

    def reader_ran(self) -> None:
        """Called by the thread that reads the heartbeats (the bridge's server loop) every few
        ms. Once it has, the watchdog trips only when that reader has run twice after the
        heartbeat was due and still saw none (a reader stalled with the heartbeats queued
        unread is not a lost link), or when the reader itself has been silent for
        ``reader_stall_limit_s`` (it is gone)."""
        now = self.clock()
        last = self._beats[2]
        self._beats[1] = now if math.isnan(last) else last
        self._beats[2] = now

    def reader_gone(self) -> None:
        """The heartbeat reader will not run again (its process ended): the watchdog trips."""
        self._beats[1] = self._beats[2] = math.nan
        self._beats[0] = -math.inf

    def _heartbeat_lost(self) -> bool:
        due = self._beats[0] + self.config.heartbeat_timeout_s
        now = self.clock()
        if now <= due:
            return False
        before_last = self._beats[1]
        if math.isnan(before_last) or before_last > due:
            return True
        return now > due + self.config.reader_stall_limit_s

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
        if self.state == "walking" and self.stop_request is None and self._heartbeat_lost():
            self.stop_request = "watchdog"
            self.reason = (f"watchdog: no heartbeat for {self.config.heartbeat_timeout_s:g} s: finishing the step, "
                           "then standing")
            self._event("watchdog", reason=self.reason[len("watchdog: "):],
                        silent_s=self.clock() - self._beats[0])  # since the last heartbeat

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
        mix = self._effective_mix(old)
        new = old + mix.frequency_hz * dt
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
        while True:
            try:
                kind, args = self._commands.get_nowait()
            except queue.Empty:
                return
            ticket = args.pop("ticket", None)
            if ticket is not None and not ticket.take():
                continue  # its sender gave up waiting and answered it as not carried out
            getattr(self, f"_cmd_{kind}")(**args)

    def _abandon(self, version: str, reason: str) -> None:
        self.abandoned = {"version": version, "reason": reason}
        self._event("abandoned", version=version, reason=reason)

    def _refuse(self, command: str, reasons: list[str], reply) -> None:
        """A command the engine does not carry out in its state: an event for every client, and
        the answer to the one that sent it."""
        self._event("refused", command=command, reasons=reasons)
        if reply is not None:
            reply(False, reasons, self.state)

    def _cmd_stage(self, staged: StagedSet, reply: Callable[[bool, list[str], str], None] | None = None) -> None:
        """Stage ``staged`` for the next cycle boundary (or the next start). ``reply(staged?,
        reasons, applies)`` is called from the engine thread with the outcome, so the bridge
        answers a push with what the engine did, not with what the check said before."""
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

    def _cmd_start(self, reply=None) -> None:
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

    def _cmd_stop(self, reply=None) -> None:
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

    def _cmd_estop(self) -> None:
        if self.state == "closed":
            return
        self.faults = []
        self._safe_stop("estop", "e-stop: goals move to the stand pose at the servos' speed limit")

    def _cmd_reset(self, reply=None) -> None:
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

    def _cmd_disturb(self, impulse_n_s) -> None:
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
        sample = {
            "t": self.time_s, "tick": self.tick_index, "state": self.state, "phase": self.phase,
            "applied_version": self.applied_version,
            "ramp": None if ramp is None else {"kind": ramp.kind, "version": ramp.target.version,
                                               "progress": ramp.weight(self.phase)},
            "goal_rad": self.goal, "measured_rad": m.position_rad, "current_a": m.current_a,
            "gyro_rad_s": m.gyro_rad_s, "accel_m_s2": m.accel_m_s2, "torso_quat_wxyz": m.torso_quat_wxyz,
            "torso_position_m": m.torso_position_m, "cop_m": m.cop_m, "foot_force_n": m.foot_force_n,
            "fallen": bool(m.fallen), "late_ms": late_s * 1e3, "compute_ms": compute_s * 1e3,
        }
        with self._telemetry_cv:
            self.telemetry_seq += 1
            sample["seq"] = self.telemetry_seq
            self.telemetry.append(sample)
            self._telemetry_cv.notify_all()

    def samples_since(self, seq: int, timeout_s: float = 0.0) -> list[dict]:
        """Telemetry samples after ``seq`` (waits up to ``timeout_s`` for one)."""
        with self._telemetry_cv:
            if self.telemetry_seq <= seq and timeout_s > 0:
                self._telemetry_cv.wait(timeout_s)
            if self.telemetry_seq <= seq:
                return []
            n = min(self.telemetry_seq - seq, len(self.telemetry))
            return list(self.telemetry)[-n:]

    def loop_stats(self, ticks: int = 1000) -> dict:
        """Lateness of the last ``ticks`` ticks [ms], with the counts of ticks run and missed."""
        # from the end: the deque holds 200 000 values
        late = np.fromiter(itertools.islice(reversed(self.lateness_s), ticks), float)
        if late.size == 0:
            return {"ticks": 0}
        return {"ticks": self.tick_index, "late_p50_ms": float(np.median(late) * 1e3),
                "late_p99_ms": float(np.percentile(late, 99) * 1e3), "late_max_ms": float(late.max() * 1e3),
                "missed_ticks": self.missed_ticks, "sim_lag_s": self.sim_lag_s}

    def status(self) -> dict:
        # called from other threads: each attribute the engine may set to None is read once
        staged, walk, ramp, phase = self.staged, self.walk, self.ramp, self.phase
        return {
            # phase: where in the gait cycle [0, 1); cycles: cycles walked since the start
            "state": self.state, "reason": self.reason, "phase": phase % 1.0, "cycles": phase, "time_s": self.time_s,
            "applied_version": self.applied_version,
            "staged_version": None if staged is None else staged.gait.version,
            "walking_version": None if walk is None else walk.gait.version,
            "ramp": None if ramp is None else {"kind": ramp.kind, "version": ramp.target.version,
                                               "progress": ramp.weight(phase)},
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
        self._running.set()
        self._thread = threading.Thread(target=self._loop, name="gaitdeck-engine", daemon=True)
        self._thread.start()

    def stop_loop(self, release: bool = False) -> None:
        self._running.clear()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.state = "closed"
        self.backend.close(release=release)

    def _loop(self) -> None:
        dt = self.config.dt_s
        lockstep = bool(self.backend.simulated_time)  # see "Late ticks" in the module doc
        t0 = time.perf_counter()
        k = 0
        while self._running.is_set():
            deadline = t0 + k * dt
            now = time.perf_counter()
            if deadline > now:
                time.sleep(deadline - now)
                now = time.perf_counter()
            late = now - deadline
            if lockstep:  # every tick runs, back to back while behind; beyond the catch-up, give up
                drop = math.ceil((late - self.config.lockstep_catchup_s) / dt - 1e-9)
                if drop > 0:
                    t0 += drop * dt
                    self.missed_ticks += drop
                    self.sim_given_up_s += drop * dt
                    late -= drop * dt
                self.sim_lag_s = self.sim_given_up_s + late
                elapsed = dt
            else:  # keep real time: whole ticks missed are skipped and counted
                skip = int(late // dt)
                if skip:
                    self.missed_ticks += skip
                    k += skip
                    late -= skip * dt
                elapsed = (skip + 1) * dt
            self.lateness_s.append(late)
            try:
                self.tick(elapsed, late)
            except Exception as e:  # noqa: BLE001 - the loop must never die silently
                self.faults = [{"code": "engine", "message": repr(e), "servo_id": None, "joint": None}]
                if self.state not in ("fault", "closed"):
                    self._safe_stop("fault", f"engine error: {e!r}")
            k += 1
