"""The robot API (server/api/robot_control.py) over FastAPI's TestClient and the real app, linked
to a real bridge in this process on the MuJoCo physics backend (as the built-in robot is).

What the robot does not do is a 409 with the engine's reason (a start with nothing pushed or
during an e-stop, a push during one, the lease held elsewhere); a set that fails its checks
stays a 422; ``bridge.phase`` follows the walking robot in [0, 1).
"""

from __future__ import annotations

import time

import pytest

from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware.backends import make_backend
from gaitdeck.hardware.bridge import Bridge
from gaitdeck.hardware.client import BridgeClient

from .conftest import served_client
from .test_robot_e2e import wait_status

TOKEN = "T0ken-for-the-robot-api-tests-0123456789"


@pytest.fixture(scope="module")
def bridge(profile):
    b = Bridge(make_backend("physics", profile), profile, TOKEN, get_preset("forward_walk"), port=0)
    b.start()
    yield b
    b.engine.submit("estop")
    b.stop()


@pytest.fixture(scope="module")
def api(bridge, tmp_path_factory):
    from gaitdeck.server.main import build

    app, ctx = build("127.0.0.1", None, str(tmp_path_factory.mktemp("data")), dashboard=False)
    with served_client(app, ctx) as client:
        r = client.post("/api/robot/connect", json={"url": bridge.url, "token": TOKEN})
        assert r.status_code == 200, r.text
        client.ctx = ctx
        yield client
    ctx.robot.close()
    ctx.session.close()


def conflict(r, reason_part: str, kind: str = "state") -> dict:
    assert r.status_code == 409, r.text
    body = r.json()
    assert body["kind"] == kind, body
    reasons = [e["reason"] for e in body["errors"]]
    assert any(reason_part in x for x in reasons), reasons
    return body


def test_a_start_with_nothing_pushed_is_a_409_with_the_reason(api, bridge):
    body = conflict(api.post("/api/robot/start"), "no parameter set pushed yet")
    assert body["errors"] == [{"field": "state", "reason": "no parameter set pushed yet: push one first"}]
    assert body["detail"] == "start refused: no parameter set pushed yet: push one first"
    assert bridge.engine.state == "standing"


def test_a_start_and_a_push_during_an_estop_are_409s_until_reset(api, bridge):
    assert api.post("/api/robot/estop").status_code == 200
    wait_status(api, lambda d: d["bridge"]["state"] == "estop", 20, "the e-stop")
    conflict(api.post("/api/robot/start"), "reset first")
    body = conflict(api.post("/api/robot/push", json={"version": "during-estop"}), "reset first")
    assert body["verdict"]["code"] == "robot_state" and body["verdict"]["version"] == "during-estop"
    assert bridge.engine.staged is None
    r = api.post("/api/robot/reset")
    assert r.status_code == 200 and r.json()["bridge"]["state"] == "standing", r.text


def test_a_set_that_fails_its_checks_is_still_a_422(api):
    r = api.post("/api/robot/push", json={"params": get_preset("han_figs_4_9_to_4_11").model_dump(mode="json"),
                                          "version": "unsafe"})
    assert r.status_code == 422 and r.json()["kind"] == "refused" and r.json()["verdict"]["code"] == "invalid"


def test_a_push_and_a_start_while_another_client_holds_the_lease_are_409s(api, bridge):
    with BridgeClient(bridge.url, TOKEN, name="other-operator") as other:
        other.acquire_lease(force=True)
        body = conflict(api.post("/api/robot/push", json={"version": "no-lease"}), "other-operator", kind="lease")
        assert "held by other-operator#" in body["detail"]
        conflict(api.post("/api/robot/start"), "other-operator", kind="lease")
        events = [e for e in api.get("/api/robot").json()["events"] if e.get("event") == "lease_lost"]
        assert events and events[-1]["by"].startswith("other-operator#")  # the dashboard held it before
    wait_status(api, lambda d: d["bridge"]["operator"] is None, 20, "the lease freed by the other client's close")


def test_the_bridge_phase_follows_the_walk_within_the_cycle(api, bridge):
    """It stayed at 4.00 (the end of the start's two ramps, the last event) while the robot walked."""
    r = api.post("/api/robot/push", json={"version": "phase-1"})
    assert r.status_code == 200, r.text
    assert api.post("/api/robot/start").status_code == 200
    first = wait_status(api, lambda d: d["bridge"]["state"] == "walking" and (d["bridge"].get("cycles") or 0) > 0.2,
                        20, "walking")["bridge"]
    time.sleep(0.4)
    second = api.get("/api/robot").json()["bridge"]
    period = get_preset("forward_walk").period_s
    for b in (first, second):
        assert 0.0 <= b["phase"] < 1.0 and b["phase"] == pytest.approx(b["cycles"] % 1.0, abs=1e-9), b
    assert second["cycles"] > first["cycles"] and second["time_s"] > first["time_s"]
    # the engine's own clock: cycles advance by the frequency x the engine time between the two
    assert second["cycles"] - first["cycles"] == pytest.approx((second["time_s"] - first["time_s"]) / period,
                                                               abs=0.02)
    latest = api.get("/api/robot").json()
    assert latest["bridge"]["time_s"] == latest["latest"]["t"]  # as new as the telemetry it shows
    assert api.post("/api/robot/stop").status_code == 200
    stood = wait_status(api, lambda d: d["bridge"]["state"] == "standing", 20, "standing after the stop")
    assert stood["bridge"]["reason"] == "stood down after a stop"


def test_a_verdict_from_the_bridge_that_does_not_read_is_a_503_naming_the_field(api, monkeypatch):
    """What a remote bridge answers is checked like its telemetry: a malformed verdict is the
    link's fault (503, the field named), never a 500."""
    monkeypatch.setattr(api.ctx.robot, "push", lambda params, version=None: {"type": "accepted", "version": 7,
                                                                               "reasons": "none"})
    r = api.post("/api/robot/push", json={})
    assert r.status_code == 503, r.text
    body = r.json()
    assert body["kind"] == "link" and "verdict does not read" in body["detail"], body
    assert body["errors"][0]["field"] in ("version", "reasons"), body
