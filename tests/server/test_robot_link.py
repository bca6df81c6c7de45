"""The dashboard's link to a bridge (server/robot_link.py) against real bridges in process.

Each bridge runs over the ideal backend (its engine loop in real time at 100 Hz), as in
tests/hardware/test_bridge.py. A bridge "restarts" by being stopped and started again on the
same port with the same token, as ``gaitdeck bridge`` does with its token file.
"""

from __future__ import annotations

import time

import pytest

from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware.bridge import Bridge
from gaitdeck.hardware.client import BridgeClient, BridgeError
from gaitdeck.hardware.replies import sample_problem
from gaitdeck.server import robot_link as rl
from gaitdeck.server.robot_link import RobotLink, RobotLinkError
from tests.support.quick_bridge import quick_bridge
from tests.support.waiting import wait_until

TOKEN = "T0ken-for-the-robot-link-tests-0123456789"


def make_bridge(profile, port=0, token=TOKEN):
    b = quick_bridge(profile, token, port=port)
    b.start()
    return b


@pytest.fixture
def bridges(profile):
    made = []

    def make(port=0, token=TOKEN):
        b = make_bridge(profile, port, token)
        made.append(b)
        return b

    yield make
    for b in made:
        b.engine.submit("estop")
        b.stop()  # again, for a bridge a test stopped: harmless


@pytest.fixture
def link(profile, tmp_path, monkeypatch):
    monkeypatch.setattr(rl, "RECONNECT_DELAYS_S", (0.1, 0.2), raising=False)
    made = RobotLink(profile, tmp_path)
    yield made
    made.close()


def drop_connections(bridge):
    """The network goes: every connection is cut on the bridge's side (no close handshake)."""
    for c in list(bridge.clients):
        bridge._loop.call_soon_threadsafe(c.ws.transport.abort)


# ---------------------------------------------------------------------------- a replaced link


def test_late_messages_of_a_replaced_link_are_ignored(bridges, link):
    """The old client's receiver delivers its link-lost notice (and any batch still queued)
    after connect() has attached the new one: it set the new link's error and mixed the old
    bridge's samples (another clock) into the new telemetry."""
    a, b = bridges(), bridges()
    link.connect(a.url, TOKEN)
    old = link.client
    link.connect(b.url, TOKEN)
    assert link.connected and link.error is None
    old._deliver({"type": "telemetry", "samples": [{"t": 1e6, "seq": 1}], "loop": {"ticks": 1}})
    old._deliver({"type": "link", "connected": False, "reason": "the old link closed"})
    assert link.error is None
    assert all(s["t"] != 1e6 for s in link.samples) and link.loop != {"ticks": 1}
    assert link.status()["connected"] and not link.status()["reconnecting"]


def test_a_failed_subscribe_is_a_link_error_and_leaves_no_client_open(bridges, link, monkeypatch):
    """It escaped as a BridgeError (a 500 from the API) and left the new client connected,
    its heartbeats going, with nothing holding it."""
    a = bridges()
    made = []

    def failing_subscribe(self, telemetry=True):
        made.append(self)
        raise BridgeError("timeout", "no answer to subscribe within 5 s")

    monkeypatch.setattr(BridgeClient, "subscribe", failing_subscribe)
    with pytest.raises(RobotLinkError) as info:
        link.connect(a.url, TOKEN)
    assert info.value.kind == "link" and "subscribe" in info.value.message
    assert made and not made[0].connected and made[0]._closed.is_set()
    assert link.client is None and not link.connected and "subscribe" in link.error
    wait_until(lambda: len(a.clients) == 0, 3.0, "the bridge to see the client go")


# ---------------------------------------------------------------------------- the bridge restarts


def test_the_link_reconnects_when_the_bridge_restarts(bridges, link):
    """The link stayed down until someone connected again by hand, and from the panel that
    needs the token, which a dashboard started with --robot-token-file never showed."""
    a = bridges()
    port = a.port
    link.connect(a.url, TOKEN)
    link.start_recording()
    wait_until(lambda: len(link.samples) > 10, 3.0, "telemetry")
    link.push(get_preset("forward_walk"))
    assert link.last_verdict["type"] == "accepted" and link.last_pushed_params is not None
    a.stop()
    wait_until(lambda: not link.connected, 3.0, "the link down")
    assert link.error.startswith("link lost") and link.status()["reconnecting"]
    b = bridges(port=port)
    # connected comes a few lines before the reconnect thread marks itself done (same lock)
    wait_until(lambda: link.connected and not link.status()["reconnecting"], 10.0, "the link back")
    st = link.status()
    assert st["url"] == a.url and st["error"] is None and not st["reconnecting"] and st["reconnects"] == 1
    assert st["bridge"]["state"] == "standing" and len(b.clients) == 1
    assert b.operator is None  # an observer again: the lease is taken by the next command, not by reconnecting
    # a restarted bridge holds none of the old one's pushes: no verdict or "last pushed set" to compare with
    assert link.last_verdict is None and link.last_pushed_params is None
    t_new = b.engine.status()["time_s"]
    wait_until(lambda: link.samples and link.samples[-1]["t"] <= t_new + 5.0, 3.0, "the new bridge's telemetry")
    assert all(s["t"] <= t_new + 5.0 for s in link.samples)  # the old bridge's samples (its clock) are gone
    # the recording was of the old bridge's clock: finished on reconnecting, not continued
    assert not link.recording and link.last_recording is not None and link.last_recording.exists()
    assert link.stop()["type"] == "ok" and b.operator is not None  # commands work again
    with pytest.raises(RobotLinkError) as info:  # and the restarted bridge says it holds no set
        link.start()
    assert info.value.kind == "state" and "no parameter set pushed yet" in info.value.reasons[0]


def test_no_reconnect_after_a_disconnect(bridges, link):
    a = bridges()
    port = a.port
    link.connect(a.url, TOKEN)
    a.stop()
    wait_until(lambda: link.status()["reconnecting"], 3.0, "reconnecting")
    link.disconnect()
    assert not link.status()["reconnecting"]
    b = bridges(port=port)
    time.sleep(1.0)  # several retry periods
    assert not link.connected and len(b.clients) == 0


def test_a_bridge_that_restarts_with_another_token_is_not_retried_for_ever(bridges, link):
    a = bridges()
    port = a.port
    link.connect(a.url, TOKEN)
    a.stop()
    wait_until(lambda: not link.connected, 3.0, "the link down")
    b = bridges(port=port, token="another-token-another-token-0123")
    wait_until(lambda: not link.status()["reconnecting"], 10.0, "reconnecting given up")
    assert not link.connected and "token" in link.error, link.error
    time.sleep(0.5)
    assert len(b.clients) == 0


# ---------------------------------------------------------------------------- a push when the link drops


def test_a_push_whose_link_drops_has_an_unknown_verdict_not_a_plain_link_error(bridges, link, held_validation):
    """The bridge finishes a push under way when the link goes, so the set may be staged and
    walk on the next start; the dashboard said only "link lost" and kept the previous verdict."""
    import threading

    a = bridges()
    link.connect(a.url, TOKEN)
    link.start_recording()
    failed = []

    def push():
        try:
            link.push(get_preset("forward_walk"), "lost-1")
        except RobotLinkError as e:
            failed.append(e)

    pusher = threading.Thread(target=push)
    held_validation.hold()
    pusher.start()
    held_validation.wait_started()  # the bridge is checking it
    drop_connections(a)
    held_validation.open()
    pusher.join(5.0)
    assert failed and failed[0].kind == "link", failed
    e = failed[0]
    assert "lost-1" in e.message and "may be staged" in e.message, e.message
    assert link.last_verdict["type"] == "unknown" and link.last_verdict["version"] == "lost-1"
    assert "lost-1" not in link.pushed_versions
    wait_until(lambda: link.connected, 10.0, "the link back")
    wait_until(lambda: link.status()["bridge"].get("staged_version") == "lost-1", 3.0, "the status after reconnect")
    assert a.engine.status()["staged_version"] == "lost-1"  # it was: the message was right to say so


def test_a_push_whose_verdict_is_lost_is_recorded_as_unknown(bridges, link, held_validation, monkeypatch):
    from gaitdeck.hardware.recording import TelemetryRecorder

    pushes = []
    monkeypatch.setattr(TelemetryRecorder, "add_push", lambda self, v, params, verdict: pushes.append((v, verdict)))
    monkeypatch.setattr(rl, "RECONNECT_DELAYS_S", (30.0,))  # the recording stays open: no reconnect here
    a = bridges()
    link.connect(a.url, TOKEN)
    link.start_recording()
    import threading

    pusher = threading.Thread(target=lambda: pytest.raises(RobotLinkError, link.push, get_preset("forward_walk"),
                                                           "lost-2"))
    held_validation.hold()
    pusher.start()
    held_validation.wait_started()
    drop_connections(a)
    held_validation.open()
    pusher.join(5.0)
    assert pushes and pushes[-1][0] == "lost-2" and pushes[-1][1]["type"] == "unknown", pushes


def test_a_link_that_fails_while_taking_the_lease_is_a_link_error(bridges, link, monkeypatch):
    """It was reported as kind "lease" (409, "someone else has it") instead of "link" (503)."""
    a = bridges()
    link.connect(a.url, TOKEN)

    def lost(force=False):
        raise BridgeError("link", "link lost: no close frame received or sent")

    monkeypatch.setattr(link.client, "acquire_lease", lost)
    with pytest.raises(RobotLinkError) as info:
        link.start()
    assert info.value.kind == "link" and "link lost" in info.value.message


def test_a_push_that_times_out_has_an_unknown_verdict_too(bridges, link, monkeypatch):
    a = bridges()
    link.connect(a.url, TOKEN)

    def timing_out(params, version):
        raise BridgeError("timeout", "no answer to push within 30 s")

    monkeypatch.setattr(link.client, "push", timing_out)
    with pytest.raises(RobotLinkError) as info:
        link.push(get_preset("forward_walk"), "slow-1")
    assert info.value.kind == "link" and "may still be checking it" in info.value.message
    assert "may be staged" in info.value.message and "once the link is back" not in info.value.message
    assert link.last_verdict["type"] == "unknown" and link.connected


def _good_sample(t):
    legs = [[0.1] * 6, [0.2] * 6]
    return {"t": t, "state": "walking", "phase": 0.1, "goal_rad": legs, "measured_rad": legs,
            "current_a": [[0.5] * 6, [None] * 6], "gyro_rad_s": [0.0, 0.0, 0.0], "cop_m": [0.01, None]}


@pytest.mark.parametrize("bad", [
    "not a sample", {"state": "walking"}, {"t": float("nan")}, {"t": True},
    {**_good_sample(1.0), "current_a": [[1.0] * 6]},  # ragged: one leg
    {**_good_sample(1.0), "measured_rad": [[0.1] * 5, [0.1] * 6]},
    {**_good_sample(1.0), "measured_rad": [["x"] * 6, [0.1] * 6]},
    {**_good_sample(1.0), "gyro_rad_s": [0.0, 0.0]},
    {**_good_sample(1.0), "phase": "half"},
])
def test_a_malformed_telemetry_sample_from_a_bridge_is_dropped_and_counted(profile, tmp_path, bad):
    """A remote bridge's telemetry is not trusted: a malformed sample made telemetry() and
    measured_energy() raise, and GET /api/robot answered 500 until the window rotated."""
    link = RobotLink(profile, tmp_path)
    link.client = source = object()  # messages from the current link count
    assert sample_problem(bad) is not None
    link._on_message({"type": "telemetry", "samples": [_good_sample(0.0), bad, _good_sample(0.01)],
                      "loop": {"ticks": 3}}, source)
    assert [s["t"] for s in link.telemetry()] == [0.0, 0.01]
    assert link.bad_samples == 1 and link.bad_sample_reason
    assert link.measured_energy() is not None and link.loop == {"ticks": 3}
    link.client = None
    assert link.status()["bad_samples"] == 1


# ---------------------------------------------------------------------------- an older bridge


class BridgeOf04(Bridge):
    """start / stop / reset as bridge 0.4 answered them: ok at once, before the engine saw the
    command, and its refusal only as a ``refused`` event to every client (the rest is today's)."""

    async def _dispatch(self, client, msg):
        if msg.type in ("start", "stop", "reset") and client is self.operator:
            if msg.type == "start":
                self.engine.heartbeat()
            self.engine.submit(msg.type)
            return {"v": 1, "type": "ok", "re": msg.id}
        return await super()._dispatch(client, msg)


def test_a_start_an_older_bridge_refuses_is_still_a_refusal(profile, link):
    old = quick_bridge(profile, TOKEN, BridgeOf04)
    old.start()
    try:
        link.connect(old.url, TOKEN)
        with pytest.raises(RobotLinkError) as info:
            link.start()
        assert info.value.kind == "state" and info.value.reasons == ["no parameter set pushed yet: push one first"]
        link.push(get_preset("forward_walk"), "v1")
        assert "state" not in link.start()  # its plain ok, once the walking event confirmed it
        assert old.engine.state == "walking"
    finally:
        old.engine.submit("estop")
        old.stop()


@pytest.mark.parametrize("url", ["ws://127.0.0.1:99999", "ws://[::1", "ws://127.0.0.1:port", "ws://" + "h" * 300,
                                 "http://127.0.0.1:8765", "ws://:8765", "ws://127.0.0.1:0"])
def test_a_bad_bridge_url_is_refused_before_the_link_is_touched(bridges, link, url):
    """It raised ValueError (a 500 from POST /api/robot/connect) after tearing the old link down."""
    a = bridges()
    link.connect(a.url, TOKEN)
    with pytest.raises(RobotLinkError) as info:
        link.connect(url, TOKEN)
    assert info.value.kind == "bad_url" and info.value.field == "url" and len(info.value.message) < 250
    assert link.connected and link.url == a.url
