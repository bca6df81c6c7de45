"""Child processes of the tests: a ``gaitdeck bridge`` (or ``gaitdeck serve``) in its own process,
for the end-to-end tests, and whether a process has ended."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path


class GaitdeckProcess:
    """``python -m gaitdeck.server.cli ARGS`` with its output collected; ``wait_for_line``
    returns the first line matching a pattern."""

    def __init__(self, args: list[str], env: dict | None = None):
        self.args = args
        self.proc = subprocess.Popen([sys.executable, "-m", "gaitdeck.server.cli", *args], stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, bufsize=1,
                                     env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})})
        self.lines: list[str] = []
        self._cv = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            with self._cv:
                self.lines.append(line.rstrip("\n"))
                self._cv.notify_all()
        with self._cv:
            self._cv.notify_all()

    def wait_for_line(self, pattern: str, timeout_s: float = 60.0) -> re.Match:
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        with self._cv:
            while True:
                for line in self.lines:
                    m = rx.search(line)
                    if m:
                        return m
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    raise RuntimeError(f"{self.args[0]} did not print {pattern!r}; output:\n" + "\n".join(self.lines))
                self._cv.wait(min(left, 0.2))

    def terminate(self, timeout_s: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        return self.proc.returncode

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait(5)


class BridgeProcess(GaitdeckProcess):
    def __init__(self, tmp: Path, backend: str = "physics", extra: list[str] | None = None):
        self.token_file = Path(tmp) / "bridge-token"
        super().__init__(["bridge", "--backend", backend, "--port", "0", "--token-file", str(self.token_file),
                          *(extra or [])])
        m = self.wait_for_line(r"robot at (ws://\S+)")
        self.url = m.group(1)
        self.token = self.token_file.read_text().strip()


def gone(pid: int, timeout_s: float) -> bool:
    """The process ended (or is a zombie left to its new parent) within ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/stat") as f:
                if f.read().rsplit(")", 1)[1].split()[0] == "Z":
                    return True
        except FileNotFoundError:
            return True
        time.sleep(0.05)
    return False


def hold_the_gil(seconds: float) -> None:
    """Hold this interpreter's GIL for ``seconds``, as a long analysis or serialisation can:
    with a switch interval longer than the hold, no other thread of this process runs until it
    ends (a single timed C call was calibrated on the fly, and lasted 0.8 s or 3 s with the load)."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(10 * seconds)
    try:
        t_end = time.perf_counter() + seconds
        while time.perf_counter() < t_end:
            sum(range(10_000))
    finally:
        sys.setswitchinterval(old)
