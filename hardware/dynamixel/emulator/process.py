"""The emulator in a process of its own: the parent's end (start, call, stop) and the child's loop.

In the same process as the SDK, the emulator's thread competes for the GIL with the SDK's
receive loop, which polls the port without sleeping; that adds about 0.5 ms median (p99 5 ms) to
every transaction and would hide the real bus timing. So by default a chain runs in a child
(``python -m gaitdeck.hardware.dynamixel.emulator --control-fd N``), which is sent the
:class:`~.config.ChainConfig`, builds the chain in its own process and answers chain calls,
pickled over a socket pair, until told to stop or until the parent is gone (it ignores SIGINT:
a Ctrl-C meant for the parent must not take the bus away before the parent stands the robot).

Scheduling: a real servo answers after its Return Delay Time whatever the host does; this one
shares the host's CPUs. The child therefore asks for SCHED_FIFO, so its replies do not wait
behind the host's other jobs. Two delays remain on a loaded host: the kernel moves pty bytes
through a work queue of normal priority (under 4 CPU hogs on 2 cores, load 25: 1 to 4 of 1500
reads waited past 10 ms), and a controller that is itself descheduled reads the reply late. A
controller tested against this chain must survive the odd COMM_RX_TIMEOUT, as on a real bus.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import threading
from multiprocessing.connection import Connection

from ...realtime import raise_priority
from .config import ChainConfig
from .errors import ChainStateError, ServoSimError

__all__ = ["SERVO_RT_PRIORITY", "EmulatorProcess", "servo_scheduling", "serve"]

#: real-time priority of the emulator process (SCHED_FIFO, 1..99): above every normal job and
#: above the engine's (realtime.FIFO_PRIORITY, 50): a servo answers whatever its controller does
SERVO_RT_PRIORITY = 60
#: how long the parent waits for the answer to one chain call [s]
CALL_TIMEOUT_S = 10.0


class EmulatorProcess:
    """The parent's end of a running emulator process: its pty, its scheduling, its calls."""

    def __init__(self, config: ChainConfig, start_timeout_s: float):
        parent, child = socket.socketpair()
        try:
            self._proc: subprocess.Popen | None = subprocess.Popen(
                [sys.executable, "-m", "gaitdeck.hardware.dynamixel.emulator", "--control-fd", str(child.fileno())],
                pass_fds=(child.fileno(),), stdin=subprocess.DEVNULL, close_fds=True)
        finally:
            child.close()
        self._conn: Connection | None = Connection(parent.detach())
        self._lock = threading.Lock()
        self._conn.send(config)
        if not self._conn.poll(start_timeout_s):
            self._close()
            raise ChainStateError(f"the emulator process did not start within {start_timeout_s} s")
        status, value = self._conn.recv()
        if status != "ok":
            self._close()
            raise value
        self.device_path, self.scheduling = value

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    def call(self, name: str, args: tuple, kwargs: dict):
        """Run the chain call ``name`` in the emulator process; its result, or raise its error."""
        with self._lock:
            if self._conn is None:
                raise ChainStateError("the chain is not started: call start() or use it as a context manager")
            try:
                self._conn.send((name, args, kwargs))
                if not self._conn.poll(CALL_TIMEOUT_S):
                    raise ChainStateError(f"the emulator process did not answer {name}() within {CALL_TIMEOUT_S:g} s")
                status, value = self._conn.recv()
            except (EOFError, OSError) as e:
                raise ChainStateError(f"the emulator process is gone ({e!r})") from e
        if status != "ok":
            raise value
        return value

    def stop(self) -> None:
        if self._conn is not None:
            try:
                with self._lock:
                    self._conn.send(("stop", (), {}))
                    if self._conn.poll(2.0):
                        self._conn.recv()
            except (OSError, EOFError):
                pass
        self._close()

    def _close(self) -> None:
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


def servo_scheduling() -> str:
    """Put the emulator's process on SCHED_FIFO (:func:`~..realtime.raise_priority`); say what it got.

    At normal priority an emulated servo's reply waits behind every runnable job (under 4 CPU
    hogs on 2 cores: 207 of 1500 reads waited past a 10 ms timeout at normal priority, 4 with
    SCHED_FIFO).
    """
    return raise_priority(SERVO_RT_PRIORITY)


def serve(fd: int) -> None:
    """The emulator process: build the chain it is sent, answer chain calls until told to stop."""
    from .chain import CHAIN_CALLS, ServoChain

    # Ctrl-C reaches the whole process group: the parent stands the robot through this emulator
    # and then stops it, so it must outlive the signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    conn = Connection(fd)
    config: ChainConfig = conn.recv()
    scheduling = servo_scheduling()  # before the line thread starts: it inherits the policy
    try:
        chain = ServoChain.from_config(config, isolation="thread").start()
    except BaseException as e:  # report a bad config to the parent instead of dying silently
        conn.send(("err", e))
        return
    conn.send(("ok", (chain.device_path, scheduling)))
    try:
        while True:
            try:
                name, args, kwargs = conn.recv()
            except (EOFError, OSError):
                break  # the parent is gone
            if name == "stop":
                conn.send(("ok", None))
                break
            try:
                if name not in CHAIN_CALLS:
                    raise ChainStateError(f"unknown chain call {name!r}")
                conn.send(("ok", CHAIN_CALLS[name](chain, *args, **kwargs)))
            except Exception as e:
                try:
                    conn.send(("err", e))
                except Exception:
                    conn.send(("err", ServoSimError(repr(e))))
    finally:
        chain.stop()
