"""hardware/telemetry_ring.py: numbered samples, the newest kept, readers woken."""

from __future__ import annotations

import threading
import time

from gaitdeck.hardware.telemetry_ring import TelemetryRing


def test_samples_are_numbered_from_one_and_read_after_a_seq():
    ring = TelemetryRing(10)
    for i in range(3):
        ring.add({"i": i})
    assert ring.seq == 3 and [s["seq"] for s in ring.samples] == [1, 2, 3]
    assert [s["i"] for s in ring.since(1)] == [1, 2]
    assert ring.since(3) == []


def test_only_the_newest_are_kept_and_a_reader_far_behind_gets_those():
    ring = TelemetryRing(4)
    for i in range(10):
        ring.add({"i": i})
    assert [s["seq"] for s in ring.since(0)] == [7, 8, 9, 10]
    assert [s["seq"] for s in ring.since(8)] == [9, 10]


def test_a_waiting_reader_is_woken_by_the_next_sample():
    ring = TelemetryRing(4)
    threading.Timer(0.05, ring.add, args=({"i": 0},)).start()
    t0 = time.monotonic()
    got = ring.since(0, timeout_s=5.0)
    assert [s["seq"] for s in got] == [1] and time.monotonic() - t0 < 4.0
    assert ring.since(1, timeout_s=0.01) == []  # nothing new: empty once the wait ends
