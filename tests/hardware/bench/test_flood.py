"""The bridge walks through a network flood: a real ``gaitdeck bridge`` (emulated bus, real
time), its operator heartbeating every 100 ms, and attacker processes: 4 unauthenticated
clients looping 1 MB frames, up to 1000 idle connections reopened as they close, and a status
flood from a client with the token, for 60 s.

What must hold whatever the machine's load: no watchdog trip, the robot still walking, every
heartbeat answered within the watchdog's 0.5 s, memory bounded, the bridge's log bounded. The
round trip and the missed ticks are held to the issue's targets (p99 50 ms, 1 %) or, on a
machine so loaded that the run before the flood already misses them, to twice that baseline:
what is asserted is that the flood itself costs the operator nothing it would notice.
"""

from __future__ import annotations

from gaitdeck.hardware.bench.flood import format_flood, run_flood

FLOOD_S = 60.0


def test_the_bridge_walks_on_through_a_60_s_flood_of_every_kind():
    r = run_flood(FLOOD_S, idle_target=1000, kinds=("big", "idle", "observer"), baseline_s=5.0, log=lambda *_: None)
    print("\n" + format_flood(r))
    rtt, base = r["heartbeat_rtt_ms"], r["baseline_heartbeat_rtt_ms"]
    assert r["watchdog_trips"] == 0, r["watchdog_silent_s"]
    assert r["state_at_end"] == "walking"
    assert rtt["unanswered_10s"] == 0 and rtt["max"] < 500.0, rtt
    assert rtt["p99"] < max(50.0, 2.0 * base["p99"]), (rtt, base)
    assert r["missed_fraction"] < max(0.01, 2.0 * r["baseline_missed_fraction"]), r
    mem = r["bridge_rss_mb"]
    assert mem["max"] - mem["start"] < 64.0, mem  # the caps hold: no per-connection growth
    assert r["bridge_log"]["bytes"] < 64 * 1024, r["bridge_log"]  # one line per 10 s per kind of refusal
    a = r["attackers"]  # the attackers really attacked
    assert a["big"].get("big_closed", 0) >= 10
    assert a["idle"].get("idle_refused", 0) >= 1000
    assert a["observer"].get("status_answered", 0) + a["observer"].get("observer_closed", 0) > 0
