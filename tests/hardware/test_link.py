"""The link process (``BridgeClient(link=True)``) against a real bridge process (MuJoCo robot):
the operator's heartbeats go on while the client's interpreter is held; the link ends at once
when its client dies (kill -9) and the watchdog stands the robot; a client stopped for longer
than the silence bound is stood too; the bridge's refusals pass through unchanged."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware import link as L
from gaitdeck.hardware.client import BridgeClient, BridgeError

from gaitdeck.hardware.bridge_main import READY
from tests.support.processes import gone, hold_the_gil

PERIOD_S = get_preset("forward_walk").period_s


class _Bridge:
    """``gaitdeck bridge --backend physics`` in its own process (never this interpreter)."""

    def __init__(self, tmp):
        token_file = tmp / "token"
        self.proc = subprocess.Popen([sys.executable, "-m", "gaitdeck.server.cli", "bridge", "--backend", "physics",
                                      "--port", "0", "--token-file", str(token_file)], stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self.lines = []
        for line in self.proc.stdout:
            self.lines.append(line)
            m = READY.search(line)
            if m:
                self.url = m.group(1)
                break
        else:
            raise RuntimeError("the bridge did not start:\n" + "".join(self.lines))
        self.token = token_file.read_text().strip()


@pytest.fixture
def bridge(tmp_path_factory):
    """A fresh bridge and robot per test: one shared by the module was handed on fallen (a
    forward walk started right after another test's stand-down fell about 1 run in 3), and a
    fallen robot has no watchdog to trip."""
    b = _Bridge(tmp_path_factory.mktemp("bridge"))
    yield b
    b.proc.send_signal(signal.SIGTERM)
    assert b.proc.wait(30) == 0


def walk(client: BridgeClient, version: str) -> None:
    mark = client.mark()
    client.acquire_lease(force=True)
    v = client.push(get_preset("forward_walk").model_dump(mode="json"), version)
    assert v["type"] == "accepted", v
    client.start()
    client.wait_for(lambda m: m.get("event") == "applied" and m.get("version") == version, 6 * PERIOD_S + 10,
                    since=mark)


def stand(client: BridgeClient) -> None:
    if client.status()["state"] == "walking":
        mark = client.mark()
        client.stop()
        client.wait_for(lambda m: m.get("event") == "standing", 3 * PERIOD_S + 5, since=mark)


def test_the_heartbeats_go_on_while_the_clients_interpreter_is_held(bridge):
    with BridgeClient(bridge.url, bridge.token, name="linked", link=True) as client:
        walk(client, "link-gil")
        mark = client.mark()
        hold_the_gil(1.5)
        time.sleep(0.3)  # the receiver catches up
        with pytest.raises(BridgeError) as e:  # no watchdog event in what came meanwhile
            client.wait_for(lambda m: m.get("event") == "watchdog", 0.5, since=mark)
        assert e.value.code == "timeout"
        assert client.status()["state"] == "walking"
        stats = client.link_stats
        assert stats["heartbeats_answered"] > 20 and stats["max_heartbeat_gap_ms"] < 500, stats
        assert stats["max_client_gap_ms"] >= 1000, stats  # the link did see this process go quiet
        stand(client)
    # the control: the same hold with the heartbeats in this interpreter trips the watchdog
    with BridgeClient(bridge.url, bridge.token, name="direct") as client:
        walk(client, "direct-gil")
        mark = client.mark()
        hold_the_gil(1.5)
        client.wait_for(lambda m: m.get("event") == "watchdog", 5.0, since=mark)
        client.wait_for(lambda m: m.get("event") == "standing", 3 * PERIOD_S + 5, since=mark)


CLIENT = textwrap.dedent("""
    import sys, time
    from gaitdeck.gait.presets import get_preset
    from gaitdeck.hardware.client import BridgeClient
    c = BridgeClient(sys.argv[1], sys.argv[2], name="scripted", link=True).connect()
    t_end = time.monotonic() + 30  # a robot still standing down from the test before refuses a start
    while c.status()["state"] != "standing" and time.monotonic() < t_end:
        time.sleep(0.1)
    mark = c.mark()
    c.acquire_lease(force=True)
    assert c.push(get_preset("forward_walk").model_dump(mode="json"), "scripted")["type"] == "accepted"
    c.start()
    c.wait_for(lambda m: m.get("event") == "applied", 60, since=mark)
    time.sleep(0.5)
    print("walking", c.link_stats["pid"], flush=True)
    time.sleep(600)
""")


def scripted_client(bridge) -> tuple[subprocess.Popen, int]:
    proc = subprocess.Popen([sys.executable, "-c", CLIENT, bridge.url, bridge.token], stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    assert line.startswith("walking"), line
    return proc, int(line.split()[1])


def test_a_client_killed_with_minus_9_ends_its_link_and_the_watchdog_stands_the_robot(bridge):
    proc, link_pid = scripted_client(bridge)
    with BridgeClient(bridge.url, bridge.token, name="observer") as observer:
        assert observer.status()["state"] == "walking"
        mark = observer.mark()
        t_kill = time.monotonic()
        proc.kill()
        proc.wait(5)
        observer.wait_for(lambda m: m.get("event") == "watchdog", 3.0, since=mark)
        t_trip = time.monotonic()
        observer.wait_for(lambda m: m.get("event") == "standing", 2 * PERIOD_S + 2, since=mark)
        assert gone(link_pid, 3.0), "the link process outlived its client"
    assert t_trip - t_kill <= 0.5 + 0.5, f"watchdog {t_trip - t_kill:.2f} s after the kill"


def test_a_client_stopped_longer_than_the_silence_bound_is_stood(bridge):
    proc, link_pid = scripted_client(bridge)
    try:
        with BridgeClient(bridge.url, bridge.token, name="observer") as observer:
            mark = observer.mark()
            t_stop = time.monotonic()
            os.kill(proc.pid, signal.SIGSTOP)  # alive but silent: a hung dashboard
            observer.wait_for(lambda m: m.get("event") == "watchdog", L.DASHBOARD_SILENCE_S + 3.0, since=mark)
            t_trip = time.monotonic()
            observer.wait_for(lambda m: m.get("event") == "standing", 2 * PERIOD_S + 2, since=mark)
        # walked on through the first seconds of silence: only a longer one stands the robot
        assert t_trip - t_stop >= L.DASHBOARD_SILENCE_S, f"stood {t_trip - t_stop:.2f} s after the client stopped"
    finally:
        os.kill(proc.pid, signal.SIGCONT)
        proc.kill()
        proc.wait(5)
    assert gone(link_pid, 3.0)


def test_refusals_and_a_missing_bridge_pass_through_the_link(bridge):
    with pytest.raises(BridgeError) as e:
        BridgeClient(bridge.url, "not-the-token-000000000", link=True).connect()
    assert e.value.code == "auth"
    with pytest.raises(BridgeError) as e:
        BridgeClient("ws://127.0.0.1:9", "x" * 20, link=True).connect()
    assert e.value.code == "link" and "127.0.0.1:9" in e.value.message
    with BridgeClient(bridge.url, bridge.token, name="linked", link=True) as client:
        with pytest.raises(BridgeError) as e:
            client.push(get_preset("forward_walk").model_dump(mode="json"), "no-lease")
        assert e.value.code == "lease_required"
        assert client.call("heartbeat")["link"]["pid"] != os.getpid()  # answered by the link process
