"""End to end: the dashboard's API drives a bridge running as a separate process (MuJoCo robot).

push through /api/robot/push -> the bridge re-validates -> applied at a cycle boundary with
the version acknowledged -> telemetry shows it; refusals (token, lease, unsafe set) change
nothing; e-stop; killing the dashboard stands the robot; the recorded goals never jump.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware.client import BridgeClient, BridgeError
from gaitdeck.kinematics.profile import default_profile

from tests.support.processes import BridgeProcess, GaitdeckProcess
from tests.support.waiting import wait_until
from .conftest import free_port, served_client

PERIOD_S = get_preset("forward_walk").period_s
WATCHDOG_S = 0.5


@pytest.fixture(scope="module")
def bridge(tmp_path_factory):
    proc = BridgeProcess(tmp_path_factory.mktemp("bridge"), "physics")
    yield proc
    assert proc.terminate() == 0, "\n".join(proc.lines)


@pytest.fixture(scope="module")
def api(bridge, tmp_path_factory):
    from gaitdeck.server.main import attach_robot, build

    app, ctx = build("127.0.0.1", None, str(tmp_path_factory.mktemp("data")), dashboard=False)
    line = attach_robot(ctx, bridge.url, str(bridge.token_file))
    assert "robot bridge at" in line, line
    with served_client(app, ctx) as client:
        client.ctx = ctx
        yield client
    ctx.robot.close()
    ctx.session.close()


def wait_status(api, predicate, timeout_s: float, what: str) -> dict:
    """The robot status once ``predicate`` holds for it; on timeout, the last events and status."""
    last = {}

    def status():
        last["doc"] = doc = api.get("/api/robot").json()
        return doc if predicate(doc) else None

    def explain():
        seen = [{k: e.get(k) for k in ("event", "version", "reason") if k in e} for e in list(api.ctx.robot.events)[-8:]]
        return f"last events: {seen}; last status: {last['doc']['bridge']}"

    return wait_until(status, timeout_s, what, poll_s=0.05, explain=explain)


def events(api, kind: str) -> list[dict]:
    return [e for e in api.ctx.robot.events if e.get("event") == kind]


def doc(name: str) -> dict:
    return get_preset(name).model_dump(mode="json")


def no_sway() -> dict:
    """forward_walk without its lateral sway: the ZMP leaves the stance sole (refused)."""
    d = doc("forward_walk")
    d["y"] = {"legs": "in_phase", "terms": []}
    return d


def test_push_is_applied_at_a_cycle_boundary_and_acknowledged(api):
    r = api.post("/api/robot/record", json={"record": True})
    assert r.status_code == 200, r.text
    r = api.post("/api/robot/push", json={"params": doc("forward_walk"), "version": "e2e-1"})
    assert r.status_code == 200, r.text
    verdict = r.json()
    assert verdict["type"] == "accepted" and verdict["version"] == "e2e-1"
    assert verdict["summary"]["min_zmp_margin_m"] > 0.005
    assert api.post("/api/robot/start").status_code == 200
    st = wait_status(api, lambda d: d["bridge"].get("applied_version") == "e2e-1", 6 * PERIOD_S + 5, "e2e-1 applied")
    assert st["bridge"]["state"] == "walking"
    # from stand: the sway alone for the entry cycles (phase 0 to 2), then the set's ramp from
    # that whole cycle, acknowledged when it ended
    applying = [e for e in events(api, "applying") if e["version"] == "e2e-1"]
    assert applying and applying[-1]["at_phase"] == 2.0
    applied = [e for e in events(api, "applied") if e["version"] == "e2e-1"]
    assert applied and abs(applied[-1]["phase"] - (2.0 + applying[-1]["ramp_cycles"])) < 0.05
    # telemetry shows it
    time.sleep(0.3)
    samples = api.get("/api/robot/telemetry", params={"seconds": 0.2}).json()["samples"]
    assert samples and all(s["applied_version"] == "e2e-1" for s in samples)
    assert not any(s["fallen"] for s in samples)

    # a second set while walking: staged, ramped in from the next whole cycle
    r = api.post("/api/robot/push", json={"params": doc("march_in_place"), "version": "e2e-2"})
    assert r.status_code == 200 and r.json()["applies"] == "at the next cycle boundary", r.text
    wait_status(api, lambda d: d["bridge"].get("applied_version") == "e2e-2", 6 * PERIOD_S + 5, "e2e-2 applied")
    at = [e for e in events(api, "applying") if e["version"] == "e2e-2"][-1]["at_phase"]
    assert at >= 1.0 and at == math.floor(at)


def test_an_unsafe_set_is_refused_with_its_reasons_and_the_gait_goes_on(api):
    before = api.get("/api/robot").json()["bridge"]
    assert before["state"] == "walking"
    r = api.post("/api/robot/push", json={"params": no_sway(), "version": "unsafe-1"})
    assert r.status_code == 422, r.text
    body = r.json()
    assert body["kind"] == "refused"
    reasons = " ".join(e["reason"] for e in body["errors"])
    assert "ZMP" in reasons and "support polygon" in reasons
    time.sleep(0.3)
    after = api.get("/api/robot").json()["bridge"]
    assert after["state"] == "walking"
    assert after["applied_version"] == before["applied_version"]
    assert after["staged_version"] is None


def test_push_without_the_token_or_the_lease_is_refused(api, bridge):
    with pytest.raises(BridgeError) as e:
        BridgeClient(bridge.url, "not-the-token-000000000").connect()
    assert e.value.code == "auth"
    with BridgeClient(bridge.url, bridge.token, name="observer") as observer:
        with pytest.raises(BridgeError) as e:
            observer.push(doc("march_in_place"), "sneaky")
        assert e.value.code == "lease_required"
        with pytest.raises(BridgeError) as e:
            observer.acquire_lease()  # the dashboard holds it
        assert e.value.code == "lease_held"
        with pytest.raises(BridgeError) as e:
            observer.start()
        assert e.value.code == "lease_required"
    assert api.get("/api/robot").json()["bridge"]["state"] == "walking"
    r = api.post("/api/robot/connect", json={"url": bridge.url, "token": "wrong-token-000000000000"})
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "token"
    # the failed connect left no link: connect again with the right token
    r = api.post("/api/robot/connect", json={"url": bridge.url, "token": bridge.token})
    assert r.status_code == 200, r.text


def test_estop_leaves_the_gait_within_a_tick_and_stands_without_a_jump(api):
    api.post("/api/robot/record", json={"record": True})
    r = api.post("/api/robot/push", json={"params": doc("forward_walk"), "version": "e2e-3"})
    assert r.status_code == 200, r.text
    r = api.post("/api/robot/start")
    if r.status_code == 409 and "once it stands" in r.text:
        # the link change of the test before let the watchdog stand the robot: a start waits for that
        wait_status(api, lambda d: d["bridge"]["state"] == "standing", 10, "the stand-down the last test left")
        r = api.post("/api/robot/start")
    assert r.status_code == 200, r.text
    wait_status(api, lambda d: d["bridge"]["state"] == "walking" and d["latest"] and d["latest"]["phase"] > 0.7,
                10, "walking")
    assert api.post("/api/robot/estop").status_code == 200
    wait_status(api, lambda d: d["bridge"]["state"] == "estop", 2, "estop")
    time.sleep(1.5)  # the slowest joint travels at most ~1 rad in that time: the stand pose is reached
    assert api.post("/api/robot/record", json={"record": False}).status_code == 200
    samples = read_recording(api)
    states = [s["state"] for s in samples]
    k = states.index("estop")
    assert states[k - 1] == "walking"
    goals = np.array([s["goal_rad"] for s in samples], dtype=float)
    times = np.array([s["t"] for s in samples])
    vmax = default_profile().max_joint_speed_rad_s
    stand = goals[-1]
    dist = np.abs(goals[k - 1:] - stand)
    assert np.all(np.diff(dist, axis=0) <= 1e-9), "every joint moves straight to the stand pose"
    assert np.allclose(goals[-20:], stand, atol=1e-9), "the stand pose is reached and held"
    # the goal on the e-stop tick is already off the gait's path: it moved toward the stand pose
    assert np.all(dist[1] <= dist[0] + 1e-12) and np.any(dist[1] < dist[0] - 1e-6)
    check_no_jump(goals, times, vmax)
    assert api.post("/api/robot/reset").status_code == 200
    wait_status(api, lambda d: d["bridge"]["state"] == "standing", 2, "standing after reset")


def read_recording(api) -> list[dict]:
    import io
    import json

    from mcap.reader import make_reader

    r = api.get("/api/robot/recording")
    assert r.status_code == 200, r.text
    reader = make_reader(io.BytesIO(r.content))
    out = []
    for schema, channel, message in reader.iter_messages(topics=["/robot/telemetry"]):
        assert schema.name == "gaitdeck.RobotTelemetry"
        out.append(json.loads(message.data))
    assert out
    return out


def check_no_jump(goals: np.ndarray, times_s: np.ndarray, vmax: np.ndarray) -> None:
    """No goal moves more than the servo travels between two samples (engine time: a tick
    that ran late covers the ticks it missed)."""
    steps = np.abs(np.diff(goals, axis=0))
    allowed = vmax * np.diff(times_s)[:, None, None]
    assert np.all(steps <= allowed + 1e-9), f"worst step / allowed: {(steps / allowed).max():.3f}"


def test_the_whole_recording_has_no_goal_jump(api):
    """Over pushes, ramps, walking, e-stop and reset: the first recording (test 1 onwards)."""
    api.post("/api/robot/record", json={"record": False})
    samples = read_recording(api)
    goals = np.array([s["goal_rad"] for s in samples], dtype=float)
    check_no_jump(goals, np.array([s["t"] for s in samples]), default_profile().max_joint_speed_rad_s)


def test_killing_the_dashboard_trips_the_watchdog_and_stands_within_one_cycle_of_it(bridge, api, tmp_path):
    api.ctx.robot.disconnect()  # the in-test dashboard lets go of the lease
    port = free_port()
    dash = GaitdeckProcess(["serve", "--port", str(port), "--data-dir", str(tmp_path), "--robot", bridge.url,
                            "--robot-token-file", str(bridge.token_file)])
    try:
        url = dash.wait_for_line(r"dashboard at (\S+)", 60).group(1)
        dash.wait_for_line(r"robot bridge at ws://", 60)
        import httpx

        web = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30)
        deadline = time.monotonic() + 30
        while True:  # the URL line comes just before uvicorn listens; opening it gives the session cookie
            try:
                if web.get(url, follow_redirects=False).status_code == 303:
                    break
            except httpx.HTTPError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        r = web.post("/api/robot/push", json={"params": doc("forward_walk"), "version": "kill-1"})
        assert r.status_code == 200, r.text
        assert web.post("/api/robot/start").status_code == 200
        with BridgeClient(bridge.url, bridge.token, name="observer") as observer:
            observer.wait_for(lambda m: m.get("event") == "applied" and m.get("version") == "kill-1", 6 * PERIOD_S + 5,
                              since=0)
            mark = observer.mark()
            t_kill = time.monotonic()
            dash.kill()
            trip = observer.wait_for(lambda m: m.get("event") == "watchdog", 5.0, since=mark)
            t_trip = time.monotonic()
            stood = observer.wait_for(lambda m: m.get("event") == "standing", 2 * PERIOD_S + 5.0, since=mark)
            t_stand = time.monotonic()
            status = observer.status()
            assert status["state"] == "standing"
    finally:
        dash.kill() if dash.proc.poll() is None else None
    # the engine's own clock: how long the link was silent when it tripped (the heartbeats came
    # from the killed dashboard's link process), and the stand-down in ticks (a late tick slows
    # the gait, never skips it): at most one cycle
    assert trip["silent_s"] <= WATCHDOG_S + 0.3, trip
    rate = status["rate_hz"]
    assert stood["tick"] - trip["tick"] <= PERIOD_S * rate + 2, (trip, stood)
    print(f"killed -> watchdog {t_trip - t_kill:.2f} s (silent {trip['silent_s']:.2f} s) -> standing "
          f"{t_stand - t_trip:.2f} s, {stood['tick'] - trip['tick']} ticks (cycle {PERIOD_S:.2f} s)")
