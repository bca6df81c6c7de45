"""The built-in robot as a child process of the dashboard: started and stopped by it, a failed
start reported with the child's words, no orphan when the dashboard is killed -9 (the robot
stands first), and ``gaitdeck serve`` stopped with Ctrl-C: exit 0, no traceback, the built-in
robot standing. Real processes and signals throughout."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import httpx
import pytest

from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware.client import BridgeClient
from gaitdeck.server.builtin_bridge import BuiltinBridge, BuiltinBridgeError
from gaitdeck.server.robot_link import RobotLink, RobotLinkError

from tests.support.processes import GaitdeckProcess, gone

from .conftest import free_port

PERIOD_S = get_preset("forward_walk").period_s


def test_a_child_that_cannot_start_is_reported_with_its_own_words(profile, tmp_path):
    bad = BuiltinBridge(profile, backend="no-such-backend")
    with pytest.raises(BuiltinBridgeError) as e:
        bad.start()
    assert "exited (2) at start" in str(e.value) and "invalid choice: 'no-such-backend'" in str(e.value)
    link = RobotLink(profile, tmp_path)
    with pytest.raises(RobotLinkError) as e:
        link.start_builtin("no-such-backend")
    assert e.value.kind == "link" and "invalid choice" in e.value.message and link.builtin is None
    assert "invalid choice" in link.status()["error"]


def test_the_token_is_handed_over_on_stdin_and_works_only_for_that_child(profile):
    b = BuiltinBridge(profile)
    try:
        b.start()
        cmdline = open(f"/proc/{b.pid}/cmdline").read()
        assert b.token not in cmdline and "--child" in cmdline
        with BridgeClient(b.url, b.token) as c:
            assert c.status()["state"] == "standing"
    finally:
        last = b.stop()
    assert last.endswith("the robot's last state: standing"), last
    assert not b.running


DASHBOARD = textwrap.dedent("""
    import sys, time, tempfile
    from gaitdeck.kinematics.profile import default_profile
    from gaitdeck.server.robot_link import RobotLink
    from gaitdeck.gait.presets import get_preset
    link = RobotLink(default_profile(), tempfile.mkdtemp())
    link.start_builtin("physics")
    link.push(get_preset("forward_walk"), "dash-1")
    link.start()
    while "pid" not in link.client.link_stats:  # the link's first answer to this process's heartbeat
        time.sleep(0.05)
    print("up", link.url, link.builtin.token, link.builtin.pid, link.client.link_stats["pid"], flush=True)
    time.sleep(600)
""")


def test_a_dashboard_killed_with_minus_9_leaves_no_orphan_and_the_robot_stands_first():
    """The dashboard here is a RobotLink in its own process (what ``gaitdeck serve`` runs), so the
    test can watch its built-in robot with the token it printed."""
    dash = subprocess.Popen([sys.executable, "-c", DASHBOARD], stdout=subprocess.PIPE, text=True)
    try:
        line = dash.stdout.readline().split()
        assert line and line[0] == "up", line
        url, token, bridge_pid, link_pid = line[1], line[2], int(line[3]), int(line[4])
        with BridgeClient(url, token, name="observer") as observer:
            observer.wait_for(lambda m: m.get("event") == "applied" and m.get("version") == "dash-1",
                              6 * PERIOD_S + 10, since=0)
            mark = observer.mark()
            dash.kill()
            dash.wait(5)
            # the link process closed at once (watchdog), the child saw its pipe close (stop): it stands
            observer.wait_for(lambda m: m.get("event") == "standing", 2 * PERIOD_S + 5, since=mark)
        assert gone(bridge_pid, 15.0), "the built-in robot's process outlived the dashboard"
        assert gone(link_pid, 5.0), "the link process outlived the dashboard"
    finally:
        if dash.poll() is None:
            dash.kill()


def _wait_health(base: str, proc: GaitdeckProcess, headers: dict, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            if httpx.get(f"{base}/api/health", timeout=1, headers=headers).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        if time.monotonic() > deadline or proc.proc.poll() is not None:
            raise AssertionError("gaitdeck serve did not come up:\n" + "\n".join(proc.lines))
        time.sleep(0.1)


def test_ctrl_c_stops_serve_cleanly_and_stands_the_walking_builtin_robot(tmp_path):
    port = free_port()
    token_file = tmp_path / "dashboard-token"
    serve = GaitdeckProcess(["serve", "--port", str(port), "--data-dir", str(tmp_path), "--token-file", str(token_file)])
    try:
        serve.wait_for_line(r"built-in simulated robot", 120)
        base = f"http://127.0.0.1:{port}"
        auth = {"Authorization": f"Bearer {token_file.read_text().strip()}"}
        _wait_health(base, serve, auth)
        assert httpx.post(f"{base}/api/robot/push", json={"version": "sigint-1"}, timeout=60, headers=auth).status_code == 200
        assert httpx.post(f"{base}/api/robot/start", timeout=30, headers=auth).status_code == 200
        deadline = time.monotonic() + 6 * PERIOD_S + 10
        while (st := httpx.get(f"{base}/api/robot", timeout=10, headers=auth).json())["bridge"].get(
                "applied_version") != "sigint-1":
            assert time.monotonic() < deadline, (st["bridge"], st["events"], st["link"], st["error"], serve.lines)
            time.sleep(0.1)
        assert st["bridge"]["state"] == "walking", (st["events"], st["link"], st["error"], serve.lines)
        bridge_pid, link_pid = st["builtin_pid"], st["link"]["pid"]
        serve.proc.send_signal(signal.SIGINT)
        assert serve.proc.wait(60) == 0
    finally:
        if serve.proc.poll() is None:
            serve.kill()
    time.sleep(0.2)  # the output reader's last lines
    out = "\n".join(serve.lines)
    assert "Traceback" not in out and "KeyboardInterrupt" not in out, out
    assert "the robot's last state: standing" in out and "gaitdeck: stopped" in out, out
    assert gone(bridge_pid, 5.0) and gone(link_pid, 5.0)
