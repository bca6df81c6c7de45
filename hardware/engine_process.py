"""The engine in a process of its own: nothing on the bridge's network can take its CPU or GIL.

:class:`EngineProcess` is the bridge's handle on an :class:`~.engine.Engine` that runs in a
child process (``spawn``: a fresh interpreter, no threads inherited). It has the calls the
bridge makes of an engine in a thread (submit with reply and ticket, heartbeat, reader_ran,
status, transition_origin, telemetry samples, loop statistics), so the bridge does not know
which one it holds.

What crosses, and how:

* heartbeats and the reader's runs: a shared array of three ``CLOCK_MONOTONIC`` times
  (the same clock in both processes), written by the network loop, read by the watchdog on
  each tick: no message to queue behind a flood;
* tickets: one shared byte per slot, settled under the array's lock, so a command the bridge
  answered "not taken" is never carried out, across the process boundary too;
* commands and the transition-origin query: one pipe to the child; replies, events, and
  every ``PUBLISH_HZ`` the new telemetry samples, the status and the loop statistics: one
  pipe back, written by a sender thread of the child (the engine thread only queues: it
  never blocks on a pipe a stalled bridge does not read). Telemetry is what is dropped when
  the bridge does not keep up (the newest ``TELEMETRY_KEPT``); events and replies never are.

If the bridge's process ends (even killed with -9) the pipe closes: the child trips the
watchdog at once, finishes the step, stands, and closes the backend holding the pose.
"""

from __future__ import annotations

import itertools
import logging
import math
import multiprocessing as mp
import os
import queue
import signal
import threading
import time
from collections import deque
from typing import Callable

from ..kinematics.profile import RobotProfile
from .backends.base import Backend, BackendError
from .engine import Engine, EngineConfig, StagedSet, TransitionOrigin
from .realtime import raise_priority

log = logging.getLogger("gaitdeck.engine")
PUBLISH_HZ = 50.0
TICKET_SLOTS = 1024
TELEMETRY_KEPT = 4096
START_TIMEOUT_S = 120.0  # a fresh interpreter, numpy, the backend's bring-up (MuJoCo compiles its model)
RPC_TIMEOUT_S = 2.0
ORPHAN_STAND_TIMEOUT_S = 10.0
_PENDING, _TAKEN, _CANCELLED = 0, 1, 2


class SharedTicket:
    """A :class:`~.engine_commands.Ticket` whose claim lives in shared memory: taken in the child or
    cancelled in the bridge, whichever comes first."""

    def __init__(self, slots, slot: int):
        self._slots, self.slot = slots, slot

    def _settle(self, to: int) -> bool:
        with self._slots.get_lock():
            if self._slots[self.slot] == _PENDING:
                self._slots[self.slot] = to
            return self._slots[self.slot] == to

    def take(self) -> bool:
        return self._settle(_TAKEN)

    def cancel(self) -> bool:
        return self._settle(_CANCELLED)


class BackendInfo:
    """What the bridge reads of a backend that lives in the engine's process."""

    def __init__(self, description: dict, simulated_time: bool):
        self._description, self.simulated_time = description, simulated_time

    def describe(self) -> dict:
        return dict(self._description)


class EngineProcess:
    """An :class:`~.engine.Engine` over ``backend_factory()`` (a picklable callable that
    builds the backend: it is built in the child), run in a process of its own."""

    def __init__(self, backend_factory: Callable[[], Backend], profile: RobotProfile, initial: StagedSet,
                 config: EngineConfig | None = None, on_event: Callable[[dict], None] | None = None):
        self.config = config or EngineConfig()
        self.on_event = on_event or (lambda event: None)
        self._ctx = mp.get_context("spawn")
        self._beats = self._ctx.RawArray("d", [time.monotonic(), math.nan, math.nan])
        self._slots = self._ctx.Array("b", TICKET_SLOTS)
        self._slot_numbers = itertools.cycle(range(TICKET_SLOTS))
        self._args = (backend_factory, profile, initial, self.config)
        self._conn = None
        self._proc = None
        self._send_lock = threading.Lock()
        self._ids = itertools.count(1)
        self._replies: dict[int, tuple[float, Callable]] = {}
        self._answers: dict[int, list] = {}
        self._answered = threading.Condition()
        self._status: dict = {"state": "starting"}
        self._stats: dict = {"ticks": 0}
        self.telemetry: deque = deque(maxlen=TELEMETRY_KEPT)
        self.telemetry_seq = 0
        self.backend: BackendInfo | None = None
        self.priority = "starting"  # what the scheduler gave the engine's process (realtime.raise_priority)
        self._ready = threading.Event()
        self._failure: str | None = None
        self._reader: threading.Thread | None = None
        self._stopping = False

    # ------------------------------------------------------------------ life cycle
    def start_loop(self, timeout_s: float = START_TIMEOUT_S) -> None:
        """Start the child; return once its backend is open and its loop runs. A backend that
        fails to open raises :class:`BackendError` with the child's reason."""
        parent, child = self._ctx.Pipe()
        self._proc = self._ctx.Process(target=_child_main, name="gaitdeck-engine",
                                       args=(child, self._beats, self._slots, *self._args))
        self._proc.start()
        child.close()
        self._conn = parent
        self._reader = threading.Thread(target=self._read, name="gaitdeck-engine-reader", daemon=True)
        self._reader.start()
        if not self._ready.wait(timeout_s):
            self._kill()
            raise RuntimeError(f"the engine process did not start within {timeout_s:g} s")
        if self._failure is not None:
            self._proc.join(5.0)
            raise BackendError(self._failure)

    def stop_loop(self, release: bool = False) -> None:
        """Stop the loop and close the backend (holding the pose unless ``release``)."""
        if self._proc is None:
            return
        self._stopping = True
        try:
            self._send(("stop", release))
        except (OSError, ValueError):
            pass  # the child is gone already
        self._proc.join(10.0)
        if self._proc.is_alive():
            log.error("the engine process did not stop within 10 s: killed")
            self._kill()
        self._status = {**self._status, "state": "closed"}
        if self._reader is not None:
            self._reader.join(2.0)

    def _kill(self) -> None:
        if self._proc is not None and self._proc.is_alive():
            self._proc.kill()
            self._proc.join(5.0)

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    # ------------------------------------------------------------------ as the bridge sees an engine
    @property
    def state(self) -> str:
        return self._status["state"]

    def status(self) -> dict:
        return dict(self._status)

    def loop_stats(self, ticks: int = 1000) -> dict:
        """The child's statistics over its last 1000 ticks, as of its last publication."""
        return dict(self._stats)

    def new_ticket(self) -> SharedTicket:
        slot = next(self._slot_numbers)
        with self._slots.get_lock():
            self._slots[slot] = _PENDING
        return SharedTicket(self._slots, slot)

    def submit(self, kind: str, reply: Callable | None = None, ticket: SharedTicket | None = None, **args) -> None:
        reply_id = None
        if reply is not None:
            reply_id = next(self._ids)
            now = time.monotonic()
            # a reply never comes for a command whose ticket was cancelled: forget those
            for k in [k for k, (t, _) in self._replies.items() if now - t > 60.0]:
                self._replies.pop(k, None)
            self._replies[reply_id] = (now, reply)
        try:
            self._send(("submit", kind, args, reply_id, -1 if ticket is None else ticket.slot))
        except (OSError, ValueError):
            pass  # the engine process is gone: the command is not carried out (the ticket times out)

    def heartbeat(self) -> None:
        self._beats[0] = time.monotonic()

    def reader_ran(self) -> None:
        now, last = time.monotonic(), self._beats[2]
        self._beats[1] = now if math.isnan(last) else last
        self._beats[2] = now

    def transition_origin(self, with_phase: bool = True) -> TransitionOrigin:
        """Asked of the child (a few ms); raises RuntimeError if it does not answer in time."""
        rpc = next(self._ids)
        self._send(("origin", rpc, with_phase))
        t_end = time.monotonic() + RPC_TIMEOUT_S
        with self._answered:
            while rpc not in self._answers:
                left = t_end - time.monotonic()
                if left <= 0 or self._failure is not None or not self._ready.is_set():
                    raise RuntimeError("the engine process did not answer where a new set would start")
                self._answered.wait(left)
            return self._answers.pop(rpc)

    def samples_since(self, seq: int, timeout_s: float = 0.0) -> list[dict]:
        kept = list(self.telemetry)
        return [s for s in kept if s["seq"] > seq]

    # ------------------------------------------------------------------ the pipes
    def _send(self, msg) -> None:
        with self._send_lock:
            self._conn.send(msg)

    def _read(self) -> None:
        conn = self._conn
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                break
            kind = msg[0]
            if kind == "tick":
                _, samples, status, stats = msg
                self._status, self._stats = status, stats
                self.telemetry.extend(samples)
                if samples:
                    self.telemetry_seq = samples[-1]["seq"]
            elif kind == "event":
                self._status = msg[2]
                self.on_event(msg[1])
            elif kind == "reply":
                _, reply_id, status, outcome = msg
                self._status = status
                entry = self._replies.pop(reply_id, None)
                if entry is not None:
                    entry[1](*outcome)
            elif kind == "answer":
                with self._answered:
                    self._answers[msg[1]] = msg[2]
                    self._answered.notify_all()
            elif kind == "ready":
                _, description, simulated_time, status, self.priority = msg
                self.backend = BackendInfo(description, simulated_time)
                self._status = status
                self._ready.set()
            elif kind == "failed":
                self._failure = msg[1]
                self._ready.set()
        if self._status.get("state") != "closed":
            self._status = {**self._status, "state": "closed"}
            if self._ready.is_set() and self._failure is None and not self._stopping:
                log.error("the engine process ended: the bridge has no robot (state closed)")
        with self._answered:
            self._answered.notify_all()


# ---------------------------------------------------------------------- the child
def _child_main(conn, beats, slots, backend_factory, profile, initial, config) -> None:
    # Ctrl-C in the bridge's terminal is for the bridge, which stands the robot through us:
    # out of its process group (with the emulator we may start), and deaf to SIGINT
    os.setpgrp()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    logging.basicConfig(level=logging.WARNING, format="gaitdeck engine: %(levelname)s %(message)s")
    out: queue.SimpleQueue = queue.SimpleQueue()
    holder: dict = {}

    def on_event(event: dict) -> None:  # engine thread: queue, never block
        engine = holder.get("engine")
        out.put(("event", event, engine.status() if engine is not None else {"state": event.get("state")}))

    priority = raise_priority(config.rt_priority if config is not None else EngineConfig().rt_priority)
    try:
        backend = backend_factory()
        engine = Engine(backend, profile, initial, config, on_event=on_event, beats=beats)
        holder["engine"] = engine
        engine.start_loop()
    except Exception as e:  # noqa: BLE001 - told to the bridge, which raises it
        conn.send(("failed", f"{type(e).__name__}: {e}"[:500]))
        conn.close()
        return
    conn.send(("ready", backend.describe(), bool(backend.simulated_time), engine.status(), priority))
    sender = threading.Thread(target=_sender, args=(conn, out, engine), name="gaitdeck-engine-sender", daemon=True)
    sender.start()
    release = False
    try:
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):  # the bridge is gone: stand, then close holding the pose
                log.warning("the bridge's process is gone: finishing the step and standing (state %s)", engine.state)
                engine.reader_gone()
                t_end = time.monotonic() + ORPHAN_STAND_TIMEOUT_S
                while engine.state == "walking" and time.monotonic() < t_end:
                    time.sleep(0.02)
                log.warning("%s; closing the backend holding the pose", engine.state)
                break
            kind = msg[0]
            if kind == "submit":
                _, command, args, reply_id, slot = msg
                if reply_id is not None:
                    args["reply"] = (lambda rid: lambda *outcome: out.put(("reply", rid, engine.status(), outcome)))(
                        reply_id)
                if slot >= 0:
                    args["ticket"] = SharedTicket(slots, slot)
                engine.submit(command, **args)
            elif kind == "origin":
                out.put(("answer", msg[1], engine.transition_origin(with_phase=msg[2])))
            elif kind == "stop":
                release = bool(msg[1])
                break
    finally:
        engine.stop_loop(release=release)
        out.put(None)
        sender.join(5.0)
        conn.close()


def _sender(conn, out: queue.SimpleQueue, engine: Engine) -> None:
    """Everything the child tells the bridge, in order, from one thread."""
    period = 1.0 / PUBLISH_HZ
    seq = 0
    next_publish = time.monotonic() + period
    while True:
        try:
            item = out.get(timeout=max(0.0, next_publish - time.monotonic()))
        except queue.Empty:
            item = ()
        try:
            if item:
                conn.send(item)
            if item is None or time.monotonic() >= next_publish:  # and a last one at the end
                samples = engine.samples_since(seq)
                if samples:
                    seq = samples[-1]["seq"]
                conn.send(("tick", samples, engine.status(), engine.loop_stats()))
                next_publish = max(next_publish + period, time.monotonic())
            if item is None:
                return
        except (OSError, ValueError):  # the bridge is gone; the main thread stands the robot
            return
