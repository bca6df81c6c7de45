"""The engine in a process of its own (hardware/engine_process.py), behind a real bridge.

The bridge is given a backend factory (as ``gaitdeck bridge`` does), so its engine runs in a
spawned child over the ideal backend in real time; the tests talk to it with the real client.
"""

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware.bridge import Bridge
from gaitdeck.hardware.bridge_main import READY
from gaitdeck.hardware.client import BridgeClient, BridgeError
from gaitdeck.hardware.engine import Engine, EngineConfig
from gaitdeck.hardware.engine_process import EngineProcess
from tests.support.processes import gone, hold_the_gil

from tests.support.ideal_backend import IdealBackend

TOKEN = "T0ken-for-the-engine-process-tests-0123456789"
RAMP = 0.5
HOLD_S = 1.0


def realtime_ideal() -> IdealBackend:
    """The ideal robot on real time (ticks skipped when late are counted missed): built in the
    engine's process, so it is a module-level function (it pickles by name)."""
    b = IdealBackend()
    b.simulated_time = False
    return b


def make_bridge(profile, backend) -> Bridge:
    b = Bridge(backend, profile, TOKEN, get_preset("march_in_place"), port=0,
               engine_config=EngineConfig(ramp_cycles=RAMP, stand_ramp_cycles=RAMP, entry_cycles=RAMP))
    b.start()
    return b


@pytest.fixture
def bridge(profile):
    b = make_bridge(profile, realtime_ideal)
    yield b
    b.engine.submit("estop")  # no stand-down to wait for at teardown
    b.stop()


def walk(client: BridgeClient, version: str) -> None:
    mark = client.mark()
    client.acquire_lease()
    v = client.push(get_preset("march_in_place").model_dump(mode="json"), version)
    assert v["type"] == "accepted", v
    client.start()
    client.wait_for(lambda m: m.get("event") == "applied" and m.get("version") == version, 10, since=mark)


def heartbeats(client: BridgeClient, stop: threading.Event) -> threading.Thread:
    def run():
        while not stop.wait(0.1):
            try:
                client.call("heartbeat")
            except BridgeError:
                return
    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def test_the_engine_runs_in_its_own_process_and_the_bridge_drives_it_as_before(bridge):
    assert isinstance(bridge.engine, EngineProcess)
    pid = bridge.engine.pid
    assert pid != os.getpid() and not gone(pid, 0.0)
    with BridgeClient(bridge.url, TOKEN, name="operator") as client:
        assert client.hello["backend"]["name"] == "ideal"
        client.subscribe()
        walk(client, "v1")
        status = client.status()
        assert status["state"] == "walking" and status["applied_version"] == "v1"
        mark = client.mark()
        batch = client.wait_for(lambda m: m.get("type") == "telemetry", 5, since=mark)
        assert batch["samples"] and batch["samples"][-1]["applied_version"] == "v1"
        assert batch["loop"]["ticks"] > 0
        mark = client.mark()
        client.stop()
        client.wait_for(lambda m: m.get("event") == "standing", 10, since=mark)
    bridge.stop()
    assert bridge.engine.state == "closed" and gone(pid, 10.0)


def _longest_gap_through_a_gil_hold(bridge) -> float:
    """The longest time [s] between two engine ticks while this interpreter's GIL is held
    HOLD_S (a late tick's real-time step is the whole gap: its samples' ``t`` differences)."""
    with BridgeClient(bridge.url, TOKEN, name="operator") as client:
        walk(client, "hold")
        seq = bridge.engine.telemetry_seq
        hold_the_gil(HOLD_S)
        client.call("heartbeat")  # the watchdog saw the reader stalled, not a lost link
        t_end = time.monotonic() + 0.5
        while time.monotonic() < t_end:
            time.sleep(0.01)  # the engine's reports of the hold come in
        times = [s["t"] for s in bridge.engine.samples_since(seq - 1)]  # from the last tick before the hold
        assert client.status()["state"] == "walking"
    assert len(times) > 10
    return max(b - a for a, b in zip(times, times[1:]))


def test_a_held_gil_in_the_bridges_process_does_not_hold_the_engine(bridge, profile):
    """The isolation the process buys: through a 1 s hold of the bridge's interpreter the
    engine in its own process keeps ticking (its longest gap is the machine's scheduling
    latency), while the same engine in a thread of the held process stops for the whole hold
    (the counter-check, in the same test)."""
    gap_in_process = _longest_gap_through_a_gil_hold(bridge)
    threaded = make_bridge(profile, realtime_ideal())
    try:
        assert isinstance(threaded.engine, Engine)
        gap_in_thread = _longest_gap_through_a_gil_hold(threaded)
    finally:
        threaded.engine.submit("estop")
        threaded.stop()
    print(f"longest gap between ticks through a {HOLD_S:g} s hold: engine process {gap_in_process * 1e3:.0f} ms, "
          f"engine thread {gap_in_thread * 1e3:.0f} ms")
    assert gap_in_thread >= 0.9 * HOLD_S, gap_in_thread
    assert gap_in_process <= 0.5 * HOLD_S, (gap_in_process, gap_in_thread)


def test_a_command_the_bridge_gave_up_on_is_never_carried_out_by_the_engine_process(bridge):
    """The ticket crosses the process boundary: the engine's process is stopped (SIGSTOP) while
    a start waits, the bridge answers engine_timeout after 2 s, and when the process runs again
    it drops the start instead of walking."""
    with BridgeClient(bridge.url, TOKEN, name="operator") as client:
        client.acquire_lease()
        assert client.push(get_preset("march_in_place").model_dump(mode="json"), "t1")["type"] == "accepted"
        os.kill(bridge.engine.pid, signal.SIGSTOP)
        try:
            with pytest.raises(BridgeError) as e:
                client.start()
            assert e.value.code == "engine_timeout"
        finally:
            os.kill(bridge.engine.pid, signal.SIGCONT)
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:
            assert client.status()["state"] == "standing"
            time.sleep(0.05)
        client.start()  # the engine takes commands again
        assert client.status()["state"] == "walking"


def _children(pid: int) -> list[int]:
    with open(f"/proc/{pid}/task/{pid}/children") as f:
        return [int(x) for x in f.read().split()]


def test_when_the_bridges_process_is_killed_the_engine_stands_the_robot_and_exits(tmp_path):
    token_file = tmp_path / "token"
    proc = subprocess.Popen([sys.executable, "-m", "gaitdeck.server.cli", "bridge", "--backend", "physics",
                             "--port", "0", "--token-file", str(token_file)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    lines = []
    try:
        for line in proc.stdout:
            lines.append(line)
            m = READY.search(line)
            if m:
                break
        else:
            raise AssertionError("the bridge did not start:\n" + "".join(lines))
        engines = _children(proc.pid)
        assert engines, "no engine process"
        stop = threading.Event()
        with BridgeClient(m.group(1), token_file.read_text().strip(), name="operator") as client:
            heartbeats(client, stop)
            mark = client.mark()
            client.acquire_lease()
            assert client.push(get_preset("march_in_place").model_dump(mode="json"), "k1")["type"] == "accepted"
            client.start()
            client.wait_for(lambda m: m.get("event") == "walking", 10, since=mark)
            proc.kill()  # -9: no stand-down from the bridge
            proc.wait(10)
            stop.set()
        rest = proc.stdout.read()  # the engine's process writes here until it exits
        assert all(gone(pid, 20.0) for pid in engines)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "the bridge's process is gone" in rest and "standing" in rest, rest


def _may_use_fifo() -> bool:
    import resource

    return os.geteuid() == 0 or resource.getrlimit(resource.RLIMIT_RTPRIO)[0] >= 50


def test_the_engine_process_runs_at_real_time_priority_when_allowed_and_says_what_it_got(bridge):
    """Every thread of the engine's process (the loop, the sender, the pipe reader) is
    SCHED_FIFO 50 where the machine allows it; else the bridge says what it got and why."""
    from gaitdeck.hardware.realtime import priority_of

    pid = bridge.engine.pid
    threads = [int(t) for t in os.listdir(f"/proc/{pid}/task")]
    assert len(threads) >= 3
    if _may_use_fifo():
        assert bridge.engine.priority == "SCHED_FIFO 50"
        assert {priority_of(t) for t in threads} == {"SCHED_FIFO 50"}
    else:
        assert bridge.engine.priority.startswith(("nice", "normal priority")) and "refused" in bridge.engine.priority
    assert priority_of(os.getpid()).startswith("nice")  # the bridge's own process is left as it was


def test_without_the_right_to_real_time_priority_the_engine_says_why(tmp_path):
    """In a child without the rights (an unprivileged user's RLIMIT_RTPRIO 0 and no
    CAP_SYS_NICE), raise_priority falls back and names the refusal."""
    code = ("import os, resource; resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0));"
            "os.setuid(65534) if os.geteuid() == 0 else None;"
            "from gaitdeck.hardware.realtime import raise_priority, priority_of;"
            "got = raise_priority(); print(got); print(priority_of(0))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         cwd=str(tmp_path))
    assert out.returncode == 0, out.stderr[-2000:]
    got, now = out.stdout.splitlines()
    assert got.startswith("nice 0 (SCHED_FIFO refused") or got.startswith("normal priority (SCHED_FIFO refused"), got
    assert now == "nice 0"
