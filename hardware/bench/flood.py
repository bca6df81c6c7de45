"""``gaitdeck bench --flood``: does the bridge stay on time whatever its network does?

A real ``gaitdeck bridge`` process (the emulated servo bus, real time) walks the forward walk
for the operator, who heartbeats every 100 ms over its own websocket and times each round
trip. Meanwhile attacker processes, all on loopback and bounded in time:

* ``big``: unauthenticated clients, each sending ~1 MB text frames in a loop (reconnecting
  when closed);
* ``idle``: connections that never authenticate, kept open (reopened when closed) up to a
  target count;
* ``observer``: a client with the token flooding ``status`` requests as fast as it can, and
  logging in again when closed for it.

Each attacker connects from an address of its own (127.0.0.2-4; the operator is 127.0.0.1).

Printed: watchdog trips, ticks and missed ticks (from the bridge's loop statistics),
heartbeat round trip p50 / p99 / max, the bridge's resident memory over the run, and what the
attackers achieved (frames sent, connections refused, requests answered or limited).
"""

from __future__ import annotations

import asyncio
import json
import multiprocessing as mp
import os
import queue
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HEARTBEAT_PERIOD_S = 0.1


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rss_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


# ------------------------------------------------------------------------------ attackers
async def _big_frames(url: str, until: float, stats: dict, **connect) -> None:
    import websockets

    frame = json.dumps({"v": 1, "type": "hello", "protocol": 1, "pad": "x" * 1_000_000})
    while time.monotonic() < until:
        try:
            async with websockets.connect(url, max_size=None, open_timeout=5, **connect) as ws:
                while time.monotonic() < until:
                    await ws.send(frame)
                    stats["big_frames"] = stats.get("big_frames", 0) + 1
        except Exception:  # noqa: BLE001 - closed by the bridge, as it should
            stats["big_closed"] = stats.get("big_closed", 0) + 1
            await asyncio.sleep(0.01)


async def _idle(url: str, until: float, stats: dict, target: int, **connect) -> None:
    import websockets

    open_ = set()

    async def hold():
        try:
            ws = await websockets.connect(url, open_timeout=5, **connect)
        except Exception:  # noqa: BLE001
            stats["idle_refused"] = stats.get("idle_refused", 0) + 1
            return
        open_.add(ws)
        try:
            await ws.wait_closed()
            stats["idle_closed"] = stats.get("idle_closed", 0) + 1
        finally:
            open_.discard(ws)

    tasks = set()
    while time.monotonic() < until:
        while len(tasks) < target:
            t = asyncio.ensure_future(hold())
            tasks.add(t)
            t.add_done_callback(tasks.discard)
        stats["idle_max_open"] = max(stats.get("idle_max_open", 0), len(open_))
        await asyncio.sleep(0.05)
    for ws in list(open_):
        await ws.close()


async def _observer(url: str, token: str, until: float, stats: dict, **connect) -> None:
    """Status requests as fast as the socket takes them; when the bridge closes the
    connection for flooding, log in again and go on."""
    import websockets

    while time.monotonic() < until:
        try:
            async with websockets.connect(url, max_size=None, open_timeout=5, **connect) as ws:
                await ws.send(json.dumps({"v": 1, "type": "hello", "id": 1, "protocol": 1, "client": "flood"}))
                await ws.send(json.dumps({"v": 1, "type": "auth", "id": 2, "token": token}))
                n = 10

                async def reader():
                    async for raw in ws:
                        m = json.loads(raw)
                        if m.get("type") == "status":
                            stats["status_answered"] = stats.get("status_answered", 0) + 1
                        elif m.get("code") == "rate_limited":
                            stats["status_limited"] = stats.get("status_limited", 0) + 1

                r = asyncio.ensure_future(reader())
                try:
                    while time.monotonic() < until:
                        for _ in range(50):
                            n += 1
                            await ws.send(json.dumps({"v": 1, "type": "status", "id": n}))
                        await asyncio.sleep(0)
                finally:
                    r.cancel()
        except Exception as e:  # noqa: BLE001 - closed for flooding, as it should be
            stats["observer_closed"] = stats.get("observer_closed", 0) + 1
            stats["observer_last_close"] = f"{type(e).__name__}: {e}"[:120]
            await asyncio.sleep(0.01)


#: each attacker from an address of its own on loopback (all of 127/8 is this machine), as
#: attackers on other machines would be: the bridge's per-address caps then do not lump them
#: with each other or with the operator (127.0.0.1)
SOURCES = {"big": "127.0.0.2", "idle": "127.0.0.3", "observer": "127.0.0.4"}


def _attacker(kind: str, url: str, token: str, duration_s: float, out, idle_target: int = 1000,
              nice: int = 0) -> None:
    if nice:
        os.nice(nice)
    stats: dict = {}
    until = time.monotonic() + duration_s
    connect = {"local_addr": (SOURCES[kind], 0)}

    async def main():
        if kind == "big":
            await asyncio.gather(*(_big_frames(url, until, stats, **connect) for _ in range(4)))
        elif kind == "idle":
            await _idle(url, until, stats, idle_target, **connect)
        else:
            await _observer(url, token, until, stats, **connect)

    try:
        asyncio.run(asyncio.wait_for(main(), duration_s + 15.0))
    except Exception as e:  # noqa: BLE001 - report what was done
        stats["error"] = f"{type(e).__name__}: {e}"[:200]
    out.put((kind, stats))


# ------------------------------------------------------------------------------ the run
def _children(pid: int) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            return [int(x) for x in f.read().split()]
    except OSError:
        return []


def run_flood(duration_s: float = 60.0, idle_target: int = 1000, kinds=("big", "idle", "observer"), log=print,
              attacker_nice: int = 0, baseline_s: float = 10.0) -> dict:
    """The bridge walking for ``baseline_s`` with no attacker, then ``duration_s`` under all
    ``kinds`` at once. ``attacker_nice`` > 0 runs the attackers at that niceness: a model of
    attackers on other machines (their CPU is not the robot's), where 0 has them share this
    machine's cores with the bridge."""
    from websockets.sync.client import connect

    from ...gait.presets import get_preset

    tmp = Path(tempfile.mkdtemp(prefix="gaitdeck-flood-"))
    token_file = tmp / "token"
    port = _free_port()
    url = f"ws://127.0.0.1:{port}"
    bridge_log = tmp / "bridge.log"  # a file, not a pipe nobody reads: a full pipe would block its logging
    log_file = bridge_log.open("w")
    bridge = subprocess.Popen([sys.executable, "-m", "gaitdeck.server.cli", "bridge", "--backend", "servo-sim",
                               "--port", str(port), "--token-file", str(token_file)],
                              stdout=log_file, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60.0
        while not token_file.exists() or not _reachable(port):
            if bridge.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the bridge did not start: {bridge_log.read_text()[-2000:]}")
            time.sleep(0.1)
        token = token_file.read_text().strip()
        op = connect(url, max_size=None)
        ids = iter(range(1, 10**9))

        def call(type_, **fields):
            i = next(ids)
            op.send(json.dumps({"v": 1, "type": type_, "id": i, **fields}))
            while True:
                m = json.loads(op.recv(timeout=10.0))
                if m.get("type") == "telemetry":
                    last["loop"] = m.get("loop", {})
                elif m.get("type") == "event":
                    events.append(m)
                if m.get("re") == i:
                    return m

        last: dict = {}
        events: list[dict] = []
        call("hello", protocol=1, client="flood-operator")
        assert call("auth", token=token).get("authenticated"), "the operator's token was refused"
        call("subscribe", telemetry=True)
        call("lease", action="acquire")
        verdict = call("push", version="flood-1", params=get_preset("forward_walk").model_dump(mode="json"))
        if verdict.get("type") != "accepted":
            raise RuntimeError(f"forward_walk was refused: {verdict.get('reasons')}")
        call("start")
        t_walk = time.monotonic() + 10.0
        while not any(e.get("event") == "walking" for e in events) and time.monotonic() < t_walk:
            call("heartbeat")
            time.sleep(HEARTBEAT_PERIOD_S)
        engines = _children(bridge.pid)  # the engine's own process (and nothing else of the bridge's)

        loads: list[float] = []

        def beat_for(seconds: float) -> tuple[list, list, int]:
            rtts, rss, lost = [], [], 0
            t_end = time.monotonic() + seconds
            next_beat = time.monotonic()
            while time.monotonic() < t_end:
                t0 = time.perf_counter()
                try:
                    call("heartbeat")
                except TimeoutError:  # no answer within 10 s: the bridge is starved (its answer may come later)
                    lost += 1
                rtts.append(time.perf_counter() - t0)
                rss.append(_rss_mb(bridge.pid) + sum(_rss_mb(pid) for pid in engines))
                loads.append(os.getloadavg()[0])
                next_beat += HEARTBEAT_PERIOD_S
                time.sleep(max(0.0, next_beat - time.monotonic()))
            return rtts, rss, lost

        log(f"flood: walking; {baseline_s:g} s with no attacker first")
        ticks_b = last.get("loop", {}).get("ticks", 0)
        missed_b = last.get("loop", {}).get("missed_ticks", 0)
        base_rtts, _, _ = beat_for(baseline_s)
        ticks0 = last.get("loop", {}).get("ticks", 0)
        missed0 = last.get("loop", {}).get("missed_ticks", 0)
        q = mp.get_context("spawn").Queue()
        procs = [mp.get_context("spawn").Process(target=_attacker, args=(k, url, token, duration_s, q, idle_target,
                                                                         attacker_nice),
                                                 daemon=True) for k in kinds]
        for p in procs:
            p.start()
        log(f"flood: walking; {len(procs)} attacker processes ({', '.join(kinds)}) for {duration_s:g} s"
            + (f" at nice {attacker_nice}" if attacker_nice else ""))
        rtts, rss, lost = beat_for(duration_s)
        status = call("status")["status"]
        loop = dict(last.get("loop", {}))
        flood_events = list(events)
        attackers = {}
        t_results = time.monotonic() + 30.0
        while len(attackers) < len(procs) and time.monotonic() < t_results:
            call("heartbeat")  # the operator keeps its link alive while the attackers report
            try:
                kind, stats = q.get(timeout=HEARTBEAT_PERIOD_S)
                attackers[kind] = stats
            except queue.Empty:
                pass
        for p in procs:
            p.join(5.0)
            if p.is_alive():
                p.kill()
        call("stop")
        op.close()
        r = np.array(rtts) * 1e3
        b = np.array(base_rtts) * 1e3
        ticks = loop.get("ticks", 0) - ticks0
        missed = loop.get("missed_ticks", 0) - missed0
        return {
            "duration_s": duration_s, "kinds": list(kinds), "attacker_nice": attacker_nice,
            "engine_process": bool(engines),
            "baseline_heartbeat_rtt_ms": {"p50": float(np.median(b)), "p99": float(np.percentile(b, 99)),
                                          "max": float(b.max()), "n": int(b.size)},
            "baseline_missed_fraction": (missed0 - missed_b) / (ticks0 - ticks_b) if ticks0 > ticks_b else float("nan"),
            "watchdog_trips": sum(e.get("event") == "watchdog" for e in flood_events),
            "watchdog_silent_s": [e.get("silent_s") for e in flood_events if e.get("event") == "watchdog"],
            "events": [e.get("event") for e in flood_events],
            "state_at_end": status.get("state"), "ticks": ticks, "missed_ticks": missed,
            "missed_fraction": missed / ticks if ticks else float("nan"),
            "heartbeat_rtt_ms": {"p50": float(np.median(r)), "p99": float(np.percentile(r, 99)), "max": float(r.max()),
                                 "n": int(r.size), "unanswered_10s": lost},
            "bridge_rss_mb": {"start": rss[0], "max": float(np.nanmax(rss)), "end": rss[-1]},
            "attackers": attackers, "load_avg_max": max(loads[len(base_rtts):], default=float("nan")),
            "bridge_log": {"path": str(bridge_log), "bytes": bridge_log.stat().st_size,
                           "lines": len(bridge_log.read_text().splitlines())},
        }
    finally:
        bridge.terminate()
        try:
            bridge.wait(15.0)
        except subprocess.TimeoutExpired:
            bridge.kill()
        log_file.close()


def _reachable(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return True
    except OSError:
        return False


def format_flood(r: dict) -> str:
    h, m, b = r["heartbeat_rtt_ms"], r["bridge_rss_mb"], r["baseline_heartbeat_rtt_ms"]
    nice = f", attackers at nice {r['attacker_nice']}" if r["attacker_nice"] else ", attackers sharing the cores"
    lines = [
        f"bridge under a network flood ({', '.join(r['kinds'])}{nice}), {r['duration_s']:g} s walking "
        f"(load average up to {r['load_avg_max']:.1f}; engine in its own process: {'yes' if r['engine_process'] else 'no'}):",
        f"  before the flood      heartbeat round trip p50 {b['p50']:.1f} ms, p99 {b['p99']:.1f} ms; missed ticks "
        f"{r['baseline_missed_fraction'] * 100:.2f} %",
        f"  watchdog trips        {r['watchdog_trips']} (state at the end: {r['state_at_end']})",
        f"  missed ticks          {r['missed_ticks']} of {r['ticks']} ({r['missed_fraction'] * 100:.2f} %)",
        f"  heartbeat round trip  p50 {h['p50']:.1f} ms, p99 {h['p99']:.1f} ms, max {h['max']:.1f} ms ({h['n']} beats, "
        f"{h['unanswered_10s']} unanswered within 10 s)",
        f"  memory (RSS, bridge and engine) {m['start']:.0f} MB at the start, {m['max']:.0f} MB at most, {m['end']:.0f} MB at the end",
        f"  the bridge's log      {r['bridge_log']['lines']} lines, {r['bridge_log']['bytes'] / 1024:.1f} kB",
    ]
    for kind, stats in sorted(r["attackers"].items()):
        lines.append(f"  attacker {kind:<9}    " + ", ".join(f"{k} {v}" for k, v in sorted(stats.items())))
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    print(format_flood(run_flood(float(sys.argv[1]) if len(sys.argv) > 1 else 60.0,
                                 kinds=sys.argv[2].split(",") if len(sys.argv) > 2 else ("big", "idle", "observer"),
                                 attacker_nice=int(sys.argv[3]) if len(sys.argv) > 3 else 0)))
