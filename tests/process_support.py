"""Test support shared by the hardware and server tests that run real child processes."""

from __future__ import annotations

import sys
import time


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
