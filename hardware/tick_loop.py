"""The engine's real-time loop: one tick per period at absolute deadlines, in its own thread,
reporting lateness rather than hiding it.

Late ticks. After a stall the loop runs one tick for the whole time elapsed (the ticks
skipped are counted in ``missed_ticks``); the engine advances its time and the backend by
that, the gait by at most one nominal tick (see :mod:`gaitdeck.hardware.engine`). A simulated
robot (``lockstep``, the physics backend) runs in lockstep instead: every tick is exactly one
nominal dt of simulated time, never one long step with the gait held, so the same push gives
the same walk on a loaded machine as on an idle one. After a late wake-up the ticks it owes
run back to back until the simulation is back on real time; only what lies more than
``lockstep_catchup_s`` behind is given up (the deadlines are moved on, the ticks counted in
``missed_ticks``). ``sim_lag_s`` is how far the simulation is behind real time: what was
given up plus the lateness of the latest tick. Without the catch-up every scheduler delay of
a loaded machine (10-50 ms, many a second) added up for good.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections import deque
from typing import Callable

import numpy as np


class TickLoop:
    """Calls ``tick(elapsed_s, late_s)`` every ``dt_s`` [s] from a thread of its own; an
    exception from a tick goes to ``on_error`` and the loop runs on."""

    def __init__(self, dt_s: float, lockstep_catchup_s: float):
        self.dt_s = dt_s
        self.lockstep_catchup_s = lockstep_catchup_s
        self.lateness_s: deque = deque(maxlen=200_000)
        # appends (the loop) against copies (stats, other threads): numpy's fromiter over the
        # deque's iterator let the loop append mid-copy ("deque mutated during iteration")
        self._lateness_lock = threading.Lock()
        self.missed_ticks = 0
        self.sim_lag_s = 0.0  # lockstep: how far the simulation is behind real time [s]
        self.sim_given_up_s = 0.0  # lockstep: the part of the lag given up for good [s]
        self._running = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, tick: Callable[[float, float], None], on_error: Callable[[Exception], None],
              lockstep: bool) -> None:
        self._running.set()
        self._thread = threading.Thread(target=self._run, args=(tick, on_error, lockstep), name="gaitdeck-engine",
                                        daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> None:
        """End the loop after the tick under way (waits up to ``timeout_s`` for it)."""
        self._running.clear()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)

    def _run(self, tick, on_error, lockstep: bool) -> None:
        dt = self.dt_s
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
                drop = math.ceil((late - self.lockstep_catchup_s) / dt - 1e-9)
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
            with self._lateness_lock:
                self.lateness_s.append(late)
            try:
                tick(elapsed, late)
            except Exception as e:  # noqa: BLE001 - the loop must never die silently
                on_error(e)
            k += 1

    def stats(self, ticks: int, tick_index: int) -> dict:
        """Lateness of the last ``ticks`` ticks [ms], with the counts of ticks run and missed."""
        with self._lateness_lock:  # from the end: the deque holds 200 000 values
            recent = list(itertools.islice(reversed(self.lateness_s), ticks))
        late = np.asarray(recent, dtype=float)
        if late.size == 0:
            return {"ticks": 0}
        return {"ticks": tick_index, "late_p50_ms": float(np.median(late) * 1e3),
                "late_p99_ms": float(np.percentile(late, 99) * 1e3), "late_max_ms": float(late.max() * 1e3),
                "missed_ticks": self.missed_ticks, "sim_lag_s": self.sim_lag_s}


__all__ = ["TickLoop"]
