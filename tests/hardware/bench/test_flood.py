"""The bridge walks through a network flood: a real ``gaitdeck bridge`` (emulated bus, real
time), its operator heartbeating every 100 ms, and attacker processes: 4 unauthenticated
clients looping 1 MB frames, up to 1000 idle connections reopened as they close, and a status
flood from a client with the token, for 60 s.

The attackers run at nice 19: their CPU stands for other machines' on the robot's network. The
benchmark (README) also runs them on the bridge's own cores at nice 0; on a machine already
loaded by 4 CPU hogs that starved the bridge's network loop for 2.5 s (load 10-18), and the
engine stood the robot, as it must when the bridge cannot read the operator.

What must hold whatever the machine's load: no watchdog trip, the robot still walking, every
heartbeat answered, memory and the bridge's log bounded. The issue's targets (heartbeat p99
50 ms, missed ticks 1 %) are asserted when the machine has no other jobs (its load average
below its core count before the run): the bridge's network loop runs at normal priority, and
4 CPU hogs alone take it past them. A loaded machine's numbers are printed.
"""

from __future__ import annotations

import os

from gaitdeck.hardware.bench.flood import format_flood, run_flood

FLOOD_S = 60.0
RTT_P99_TARGET_MS = 50.0
MISSED_TARGET = 0.01


def test_the_bridge_walks_on_through_a_60_s_flood_of_every_kind():
    quiet = os.getloadavg()[0] < (os.cpu_count() or 1)  # fewer runnable jobs than cores before the run
    r = run_flood(FLOOD_S, idle_target=1000, kinds=("big", "idle", "observer"), attacker_nice=19, baseline_s=5.0,
                  log=lambda *_: None)
    print("\n" + format_flood(r))
    rtt = r["heartbeat_rtt_ms"]
    assert r["watchdog_trips"] == 0, r["watchdog_silent_s"]
    assert r["state_at_end"] == "walking"
    assert rtt["unanswered_10s"] == 0, rtt
    mem = r["bridge_rss_mb"]
    assert mem["max"] - mem["start"] < 64.0, mem  # the caps hold: no per-connection growth
    assert r["bridge_log"]["bytes"] < 64 * 1024, r["bridge_log"]  # one line per 10 s per kind of refusal
    a = r["attackers"]  # the attackers really attacked
    assert a["big"].get("big_closed", 0) >= 10
    assert a["idle"].get("idle_refused", 0) >= 1000
    assert a["observer"].get("status_answered", 0) > 0 and a["observer"].get("observer_closed", 0) > 0
    if quiet:  # the targets, on a machine with no other jobs (under 4 CPU hogs: p99 190 ms, a 5 s baseline 9 ms)
        assert rtt["p99"] < RTT_P99_TARGET_MS, rtt
        assert r["missed_fraction"] < MISSED_TARGET, r
