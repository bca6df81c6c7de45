"""Test support shared by the hardware and server tests that run real child processes."""

from __future__ import annotations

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
