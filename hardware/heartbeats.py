"""The engine's watchdog on its client's heartbeats, and on the thread that reads them."""

from __future__ import annotations

import math
from typing import Callable


class Heartbeats:
    """[last heartbeat, the reader's last run but one, its last run] on ``clock`` [s] (NaN: not
    yet), in ``beats``: a list, or a shared array when the heartbeats are read in another
    process (the engine process' parent writes them)."""

    def __init__(self, clock: Callable[[], float], timeout_s: float, reader_stall_limit_s: float, beats=None):
        self.clock = clock
        self.timeout_s = timeout_s
        self.reader_stall_limit_s = reader_stall_limit_s
        self.beats = beats if beats is not None else [0.0, math.nan, math.nan]
        self.beats[0] = clock()

    @property
    def last(self) -> float:
        return self.beats[0]

    def beat(self) -> None:
        self.beats[0] = self.clock()

    def reader_ran(self) -> None:
        """Called by the thread that reads the heartbeats (the bridge's server loop) every few
        ms. Once it has, the watchdog trips only when that reader has run twice after the
        heartbeat was due and still saw none (a reader stalled with the heartbeats queued
        unread is not a lost link), or when the reader itself has been silent for
        ``reader_stall_limit_s`` (it is gone)."""
        now = self.clock()
        last = self.beats[2]
        self.beats[1] = now if math.isnan(last) else last
        self.beats[2] = now

    def reader_gone(self) -> None:
        """The heartbeat reader will not run again (its process ended): the watchdog trips."""
        self.beats[1] = self.beats[2] = math.nan
        self.beats[0] = -math.inf

    def lost(self) -> bool:
        """True once the heartbeat is overdue by ``timeout_s`` as :meth:`reader_ran` says."""
        due = self.beats[0] + self.timeout_s
        now = self.clock()
        if now <= due:
            return False
        before_last = self.beats[1]
        if math.isnan(before_last) or before_last > due:
            return True
        return now > due + self.reader_stall_limit_s

    def silent_s(self) -> float:
        """Time since the last heartbeat [s]."""
        return self.clock() - self.beats[0]


__all__ = ["Heartbeats"]
