"""``gaitdeck bench --bridge``: the engine loop at 100 Hz against the emulated servo bus.

What is timed (a report, not a test):

- Loop lateness: the bridge (engine thread + WebSocket server) walks forward_walk on the
  emulated Dynamixel chain (a child process on a pty, the real SDK on this side) for
  ``seconds``; lateness = wake-up time - absolute deadline of each tick. p50 / p99 / max,
  missed ticks, and the tick's own compute time (goals, IK, clamp, one sync write, reads).
- Baseline in the same process: the same ticks driven by the naive loop (``sleep(dt)`` after
  the work, as many hand-written bridges do) for a shorter run; its period error and drift
  show what absolute deadlines buy.
- Push-to-applied: a client pushes a set while the robot walks; the time to the bridge's
  ``accepted`` answer (re-validation), to the start of the ramp (the next cycle boundary) and
  to the ``applied`` acknowledgement (the ramp of ``ramp_cycles``).
"""

from __future__ import annotations

import os
import platform
import threading
import time

import numpy as np


def _pct(values, q) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else float("nan")


def run_bridge_benchmark(seconds: float = 60.0, baseline_seconds: float = 10.0, pushes: int = 3,
                         progress=None) -> dict:
    from ...gait.presets import get_preset
    from ...kinematics.profile import default_profile
    from ..backends import BackendSpec
    from ..bridge import Bridge
    from ..client import BridgeClient

    say = progress or (lambda msg: None)
    profile = default_profile()
    walk = get_preset("forward_walk")

    # --- baseline: relative sleeps, same backend and engine, in this process
    say(f"baseline loop (sleep(dt) after each tick) for {baseline_seconds:g} s")
    base = _baseline(profile, walk, baseline_seconds)

    say(f"bridge at 100 Hz on the emulated bus for {seconds:g} s")
    token = "bench-" + "x" * 26
    # as `gaitdeck bridge` runs it: the engine and the emulated bus in a process of their own
    bridge = Bridge(BackendSpec("servo-sim", profile), profile, token, walk, port=0)
    bridge.start()
    try:
        with BridgeClient(bridge.url, token, name="bench") as client:
            client.acquire_lease()
            t0 = time.perf_counter()
            mark = client.mark()  # an "applied" before wait_for is called still counts
            v = client.push(walk.model_dump(mode="json"), "bench-0")
            assert v["type"] == "accepted", v
            client.start()
            client.wait_for(lambda m: m.get("event") == "applied", 30, since=mark)
            seq = bridge.engine.telemetry_seq
            missed0 = bridge.engine.loop_stats().get("missed_ticks", 0)
            samples = []
            push_rows = []
            sets = ["march_in_place", "forward_walk"]
            t_end = time.perf_counter() + seconds
            next_push = time.perf_counter() + max(5.0, seconds / (pushes + 1))
            k = 0
            while time.perf_counter() < t_end:
                if k < pushes and time.perf_counter() >= next_push:
                    push_rows.append(_timed_push(client, get_preset(sets[k % 2]), f"bench-{k + 1}"))
                    k += 1
                    next_push = time.perf_counter() + max(5.0, seconds / (pushes + 1))
                time.sleep(0.05)
                new = bridge.engine.samples_since(seq)
                if new:
                    samples.extend(new)
                    seq = new[-1]["seq"]
            time.sleep(0.1)  # the engine's last report
            samples.extend(bridge.engine.samples_since(seq))
            compute = [s["compute_ms"] for s in samples]
            late_ms = np.array([s["late_ms"] for s in samples], float)
            state = bridge.engine.state
            missed = bridge.engine.loop_stats().get("missed_ticks", 0) - missed0
            ticks = len(samples)
    finally:
        bridge.stop()
    wall = time.perf_counter() - t0
    return {
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}",
        "date": time.strftime("%Y-%m-%d"),
        "seconds": seconds, "ticks": int(ticks), "state_at_end": state, "wall_s": wall,
        "lateness_ms": {"p50": _pct(late_ms, 50), "p99": _pct(late_ms, 99), "max": float(late_ms.max()) if late_ms.size else None},
        "missed_ticks": int(missed),
        "tick_compute_ms": {"p50": _pct(compute, 50), "p99": _pct(compute, 99)},
        "baseline": base,
        "pushes": push_rows,
    }


def _timed_push(client, params, version: str) -> dict:
    got: dict[str, float] = {}
    done = threading.Event()

    def listen(m):
        if m.get("version") != version:
            return
        if m.get("event") == "applying":
            got["applying"] = time.perf_counter()
        elif m.get("event") == "applied":
            got["applied"] = time.perf_counter()
            done.set()

    client.add_listener(listen)
    t0 = time.perf_counter()
    verdict = client.push(params.model_dump(mode="json"), version)
    t_acc = time.perf_counter()
    done.wait(30)
    return {"version": version, "accepted": verdict["type"] == "accepted",
            "to_accepted_ms": (t_acc - t0) * 1e3,
            "to_ramp_start_s": got.get("applying", float("nan")) - t0,
            "to_applied_s": got.get("applied", float("nan")) - t0}


def _baseline(profile, walk, seconds: float) -> dict:
    """The same engine ticks, paced by ``sleep(dt)`` after the work (no absolute deadlines)."""
    from ..backends import make_backend
    from ..engine import Engine, StagedSet

    backend = make_backend("servo-sim", profile)
    engine = Engine(backend, profile, StagedSet.of(walk, "base"))
    engine.open()
    try:
        engine.submit("stage", staged=StagedSet.of(walk, "base"))
        engine.submit("start")
        dt = engine.config.dt_s
        n = int(seconds / dt)
        stamps = np.empty(n)
        t0 = time.perf_counter()
        for i in range(n):
            engine.heartbeat()
            stamps[i] = time.perf_counter()
            engine.tick(dt)
            time.sleep(dt)
        periods = np.diff(stamps) * 1e3
        drift = (stamps[-1] - t0) - (n - 1) * dt
    finally:
        backend.close()
    err = np.abs(periods - dt * 1e3)
    return {"seconds": seconds, "ticks": n, "period_ms": {"p50": _pct(periods, 50), "p99": _pct(periods, 99)},
            "period_error_ms": {"p50": _pct(err, 50), "p99": _pct(err, 99)},
            "drift_s": float(drift), "drift_percent": float(drift / (n * dt) * 100)}


def format_bridge_benchmark(r: dict) -> str:
    lat, base = r["lateness_ms"], r["baseline"]
    lines = [
        f"Bridge loop, 100 Hz, emulated Dynamixel bus (servo-sim), {r['seconds']:g} s, {r['date']}, {r['machine']}",
        f"  ticks {r['ticks']}, missed {r['missed_ticks']}, state at the end: {r['state_at_end']}",
        f"  lateness (wake-up - deadline): p50 {lat['p50']:.3f} ms, p99 {lat['p99']:.3f} ms, max {lat['max']:.2f} ms",
        f"  tick compute (goals + IK + bus): p50 {r['tick_compute_ms']['p50']:.2f} ms, p99 {r['tick_compute_ms']['p99']:.2f} ms",
        f"  baseline sleep(dt) loop ({base['seconds']:g} s): period p50 {base['period_ms']['p50']:.2f} ms "
        f"(target 10), p99 error {base['period_error_ms']['p99']:.2f} ms, drift {base['drift_percent']:.1f} % "
        f"({base['drift_s']:.2f} s); the deadline loop keeps 0 drift by construction",
        f"  p99 timing error: deadline loop {lat['p99']:.2f} ms vs baseline {base['period_error_ms']['p99']:.2f} ms "
        f"({base['period_error_ms']['p99'] / max(lat['p99'], 1e-9):.1f}x smaller)",
    ]
    for p in r["pushes"]:
        lines.append(f"  push {p['version']}: accepted after {p['to_accepted_ms']:.0f} ms, ramp from the next cycle "
                     f"boundary {p['to_ramp_start_s']:.2f} s, applied (acknowledged) {p['to_applied_s']:.2f} s")
    return "\n".join(lines)

