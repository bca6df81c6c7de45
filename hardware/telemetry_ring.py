"""The engine's telemetry ring: the latest samples, numbered, that other threads wait on."""

from __future__ import annotations

import threading
from collections import deque


class TelemetryRing:
    """The last ``size`` samples; each gets the next ``seq`` (from 1) as it is added."""

    def __init__(self, size: int):
        self.samples: deque = deque(maxlen=size)
        self.seq = 0
        self._cv = threading.Condition()

    def add(self, sample: dict) -> None:
        """Number ``sample`` (its ``seq``), keep it and wake the waiting readers."""
        with self._cv:
            self.seq += 1
            sample["seq"] = self.seq
            self.samples.append(sample)
            self._cv.notify_all()

    def since(self, seq: int, timeout_s: float = 0.0) -> list[dict]:
        """The samples after ``seq`` still held (waits up to ``timeout_s`` for one)."""
        with self._cv:
            if self.seq <= seq and timeout_s > 0:
                self._cv.wait(timeout_s)
            if self.seq <= seq:
                return []
            n = min(self.seq - seq, len(self.samples))
            return list(self.samples)[-n:]


__all__ = ["TelemetryRing"]
