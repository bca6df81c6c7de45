"""The dashboard's built-in simulated robot: ``gaitdeck bridge --child`` in a child process.

Its engine loop (100 Hz, MuJoCo steps) must not share an interpreter with the dashboard: the
analysis and the scene serialisation there hold the GIL for long stretches, and on a busy
machine the simulation fell minutes behind. The child listens on 127.0.0.1 on a free port; its
token is fresh and goes over the child's stdin (never a command line or a file), and that pipe
stays open for the child's life: when the dashboard exits or is killed (-9), the pipe closes,
the robot stands and the child exits (it also watches its parent pid, in case a copy of the pipe
lives on in a forked process). The child runs in a session of its own: a Ctrl-C in the terminal
reaches the dashboard only, which stands the robot in order (``stop``).
"""

from __future__ import annotations

import json
import secrets
import signal
import subprocess
import sys
import threading
import time
from collections import deque

from ..kinematics.errors import GaitdeckError
from ..kinematics.profile import RobotProfile

#: MuJoCo model build and a Python start on a loaded 2-core machine [s]
START_TIMEOUT_S = 120.0
#: the child stands a walking robot (up to 5 s) and closes [s]
STOP_TIMEOUT_S = 15.0


class BuiltinBridgeError(GaitdeckError, RuntimeError):
    """The child did not start; the message carries the end of its output."""


class BuiltinBridge:
    def __init__(self, profile: RobotProfile, backend: str = "physics", initial: str = "forward_walk"):
        self.profile, self.backend, self.initial = profile, backend, initial
        self.token = secrets.token_urlsafe(32)
        self.url: str | None = None
        self.proc: subprocess.Popen | None = None
        self.lines: deque[str] = deque(maxlen=200)  # the child's output (kept for errors and the log)
        self._ready = threading.Event()
        self._reader: threading.Thread | None = None

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def start(self, timeout_s: float = START_TIMEOUT_S) -> str:
        """Start the child and wait until it listens; its URL. Raises BuiltinBridgeError with
        the child's last output lines when it exits or does not come up in time."""
        from ..hardware.bridge_main import READY

        cmd = [sys.executable, "-m", "gaitdeck.server.cli", "bridge", "--child", "--backend", self.backend,
               "--host", "127.0.0.1", "--port", "0", "--params", self.initial]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, bufsize=1, close_fds=True, start_new_session=True,
                                     env=_child_env())
        handover = {"token": self.token, "profile": self.profile.source_file.model_dump(mode="json")}
        try:
            self.proc.stdin.write(json.dumps(handover) + "\n")
            self.proc.stdin.flush()  # the pipe stays open: its end is the child's parent-death signal
        except OSError:
            pass  # the child died at once: its output says why
        self._reader = threading.Thread(target=self._read, args=(READY,), name="gaitdeck-builtin-out", daemon=True)
        self._reader.start()
        deadline = time.monotonic() + timeout_s
        while not self._ready.wait(0.1):
            if self.proc.poll() is not None:
                self._reader.join(2.0)  # the last lines
                raise BuiltinBridgeError(f"the built-in {self.backend} robot exited ({self.proc.returncode}) at start: "
                                         + self._tail())
            if time.monotonic() > deadline:
                self.kill()
                raise BuiltinBridgeError(f"the built-in {self.backend} robot did not start within {timeout_s:g} s: "
                                         + self._tail())
        return self.url

    def _read(self, ready) -> None:
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            self.lines.append(line)
            m = ready.search(line)
            if m and self.url is None:
                self.url = m.group(1)
                self._ready.set()

    def _tail(self, n: int = 6) -> str:
        tail = [ln for ln in list(self.lines)[-n:] if ln.strip()]
        return " | ".join(tail) if tail else "no output"

    def stop(self, timeout_s: float = STOP_TIMEOUT_S) -> str:
        """Stand the robot and close the child (SIGTERM: the bridge stands a walking robot first);
        killed if it does not exit in time. Returns its last line (the robot's last state)."""
        if self.proc is None:
            return ""
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(signal.SIGTERM)
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.kill()
        self._close_pipes()
        return self.lines[-1] if self.lines else ""

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5.0)
        self._close_pipes()

    def _close_pipes(self) -> None:
        if self._reader is not None:
            self._reader.join(2.0)
        for f in (self.proc.stdin, self.proc.stdout):
            try:
                f.close()
            except OSError:
                pass


def _child_env() -> dict:
    import os

    return {**os.environ, "PYTHONUNBUFFERED": "1"}
