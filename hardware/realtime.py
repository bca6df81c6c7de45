"""The engine's process (and the emulated bus's) asks the kernel for priority over everything
else on the machine.

A process of its own keeps the network's work off the engine's interpreter, but not off its
cores: with three flooding clients on the robot's own 2 cores at the same priority, the
scheduler gave the engine its fair share and it missed 1.3 % of its ticks. A robot's control
loop is what must not wait, so, as ros2_control's real-time loops do, the engine asks for
``SCHED_FIFO``: a runnable FIFO thread preempts every normal one. The 100 Hz loop sleeps
between ticks (a tick takes 1-5 ms), and the kernel's RT throttling (95 % of each second by
default) keeps a runaway loop from locking a core.

Asked in the engine process's main thread for every thread it has, before the engine's own
threads and the backend's processes (the emulated bus) are started: they inherit it. Without the right (root,
``CAP_SYS_NICE`` or an ``RLIMIT_RTPRIO``, e.g. ``@robot - rtprio 60`` in
``/etc/security/limits.conf``), it falls back to a negative nice value, and else to none, and
says which it got.
"""

from __future__ import annotations

import os

FIFO_PRIORITY = 50  # mid-range: above normal threads, below the emulated servos (60) and the kernel's own (99)
NICE_FALLBACK = -10


def _threads() -> list[int]:
    """This process's threads: the caller and any already started (numpy's BLAS workers start
    at import, before the engine's code runs); Linux schedules each on its own."""
    try:
        return [0] + [int(t) for t in os.listdir("/proc/self/task") if int(t) != os.getpid()]
    except OSError:
        return [0]


def raise_priority(fifo_priority: int = FIFO_PRIORITY, nice: int = NICE_FALLBACK) -> str:
    """Make every thread of this process (and what they start afterwards) ``SCHED_FIFO`` at
    ``fifo_priority``, else ``nice``; return what it got, as a short phrase. ``fifo_priority``
    0 asks for nothing. A thread left behind would invert the priority through the GIL."""
    if fifo_priority <= 0:
        return "normal priority (not asked)"
    reasons = []
    try:
        for tid in _threads():
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(fifo_priority))
        return f"SCHED_FIFO {fifo_priority}"
    except (PermissionError, OSError, AttributeError) as e:
        reasons.append(f"SCHED_FIFO refused: {getattr(e, 'strerror', None) or e}")
    try:
        current = os.getpriority(os.PRIO_PROCESS, 0)
        if nice < current:
            for tid in _threads():
                os.setpriority(os.PRIO_PROCESS, tid, nice)
            return f"nice {nice} ({reasons[0]})"
        return f"nice {current} ({reasons[0]})"
    except (PermissionError, OSError) as e:
        reasons.append(f"nice {nice} refused: {getattr(e, 'strerror', None) or e}")
    return "normal priority (" + "; ".join(reasons) + ")"


def priority_of(pid: int) -> str:
    """What the scheduler gives process ``pid``: ``SCHED_FIFO 50``, ``nice -10``, ..."""
    policy = os.sched_getscheduler(pid)
    if policy == os.SCHED_FIFO:
        return f"SCHED_FIFO {os.sched_getparam(pid).sched_priority}"
    if policy == getattr(os, "SCHED_RR", -1):
        return f"SCHED_RR {os.sched_getparam(pid).sched_priority}"
    return f"nice {os.getpriority(os.PRIO_PROCESS, pid)}"
