"""The WebSocket bridge and its client (hardware/bridge.py, hardware/client.py), in process.

Each test starts a bridge on port 0 over the ideal backend (its engine loop in real time at
100 Hz) with short ramps (0.5 cycle) so a push is applied within about a second, and talks to
it with :class:`BridgeClient` or, for what the client would never send, a raw websocket.
"""

import json
import threading
import time

import numpy as np
import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware import protocol as P
from gaitdeck.hardware.bridge import Bridge, next_slot
from gaitdeck.hardware.client import BridgeClient, BridgeError
from gaitdeck.hardware.engine import EngineConfig
from gaitdeck.gait.player import CompiledGait, hip_y_of, joint_goals, stand_params
from gaitdeck.hardware.safety import SafetyConfig

from tests.support.ideal_backend import IdealBackend
from tests.support.waiting import wait_until

TOKEN = "T0ken-for-the-bridge-tests-0123456789abcdef"
RAMP = 0.5


def doc(name):
    return get_preset(name).model_dump(mode="json")


def no_sway() -> dict:
    """forward_walk without its lateral sway: the ZMP leaves the stance sole (refused)."""
    d = doc("forward_walk")
    d["y"] = {"legs": "in_phase", "terms": []}
    return d


class Raw:
    """A bare websocket client: sends anything, returns the answer to its id."""

    def __init__(self, url):
        self.ws = connect(url, max_size=None)
        self.unasked: list[dict] = []

    def send(self, text):
        self.ws.send(text)

    def answer(self, re=None, timeout_s=5.0):
        deadline = time.monotonic() + timeout_s
        while True:
            m = json.loads(self.ws.recv(timeout=max(0.01, deadline - time.monotonic())))
            if (m.get("re") == re) if re is not None else (m["type"] == "error" and m.get("re") is None):
                return m
            self.unasked.append(m)

    def call(self, type_, id_=1, **fields):
        self.send(json.dumps({"v": 1, "type": type_, "id": id_, **fields}))
        return self.answer(id_)

    def login(self):
        assert self.call("hello", protocol=1)["type"] == "hello"
        assert self.call("auth", id_=2, token=TOKEN)["authenticated"]
        return self

    def close(self):
        self.ws.close()


@pytest.fixture
def bridge(profile):
    backend = IdealBackend()
    backend.simulated_time = False  # a real-time robot as far as the bridge knows
    b = Bridge(backend, profile, TOKEN, get_preset("march_in_place"), port=0,
               engine_config=EngineConfig(ramp_cycles=RAMP, stand_ramp_cycles=0.5, entry_cycles=0.0))
    b.start()
    yield b
    b.engine.submit("estop")  # no need to wait for a stand-down at teardown
    wait_until(lambda: b.engine.state != "walking", 2.0)
    b.stop()
    assert backend.closed


@pytest.fixture
def clients(bridge):
    made = []

    def make(name="client"):
        c = BridgeClient(bridge.url, TOKEN, name=name).connect()
        made.append(c)
        return c

    yield make
    for c in made:
        c.close()


def collect(client):
    seen = []
    client.add_listener(seen.append)
    return seen


def events(seen, kind):
    return [m for m in seen if m.get("type") == "event" and m.get("event") == kind]


def walking(bridge, clients, applied=True):
    """An operator walking forward_walk; with ``applied``, once v1 is acknowledged applied."""
    op = clients("operator")
    seen = collect(op)
    op.acquire_lease()
    mark = op.mark()
    verdict = op.push(doc("forward_walk"), "v1")
    assert verdict["type"] == "accepted", verdict["reasons"]
    op.start()
    if applied:
        op.wait_for(lambda m: m.get("event") == "applied" and m.get("version") == "v1", 5.0, since=mark)
    else:
        wait_until(lambda: bridge.engine.state == "walking", 2.0, "walking")
    return op, seen


# ---------------------------------------------------------------------------- hello, auth


def test_hello_comes_first_then_auth(bridge):
    raw = Raw(bridge.url)
    e = raw.call("status")
    assert e["type"] == "error" and e["code"] == "hello_first"
    e = raw.call("auth", token=TOKEN)
    assert e["code"] == "hello_first"
    e = raw.call("hello", protocol=2)
    assert e["code"] == "version" and e["field"] == "protocol"
    hello = raw.call("hello", protocol=1, client="test")
    assert hello["type"] == "hello" and hello["protocol"] == 1 and hello["auth_required"] is True
    assert hello["backend"]["name"] == "ideal" and hello["rate_hz"] == 100.0 and hello["profile"] == "CHARLI-2"
    for type_ in ("status", "estop", "heartbeat", "subscribe", "push", "start"):
        fields = {"version": "v", "params": {}} if type_ == "push" else {}
        e = raw.call(type_, **fields)
        assert e["type"] == "error" and e["code"] == "auth_required", type_
    ok = raw.call("auth", token=TOKEN)
    assert ok["type"] == "ok" and ok["authenticated"] and ok["status"]["state"] == "standing"
    assert raw.call("status")["status"]["state"] == "standing"
    assert bridge.engine.state == "standing"  # the e-stop before auth did nothing
    raw.close()


def test_three_wrong_tokens_close_the_connection(bridge):
    raw = Raw(bridge.url)
    raw.call("hello", protocol=1)
    for i in range(3):
        e = raw.call("auth", id_=10 + i, token="not-the-token-at-all")
        assert e["code"] == "auth" and e["field"] == "token"
    with pytest.raises(ConnectionClosed) as info:
        raw.call("auth", id_=20, token=TOKEN)
    assert info.value.rcvd.code == 1008


def test_two_wrong_tokens_then_the_right_one(bridge):
    raw = Raw(bridge.url)
    raw.call("hello", protocol=1)
    for i in range(2):
        assert raw.call("auth", id_=10 + i, token="nope-nope-nope")["code"] == "auth"
    assert raw.call("auth", id_=12, token=TOKEN)["authenticated"]
    raw.close()


def test_client_with_a_wrong_token(bridge):
    with pytest.raises(BridgeError) as info:
        BridgeClient(bridge.url, "wrong-token-wrong-token").connect()
    assert info.value.code == "auth"


# ---------------------------------------------------------------------------- the lease


def test_one_operator_at_a_time_and_force(bridge, clients):
    a, b = clients("alice"), clients("bob")
    seen_a = collect(a)
    assert a.acquire_lease()["operator"] is True
    with pytest.raises(BridgeError) as info:
        b.acquire_lease()
    assert info.value.code == "lease_held" and "alice" in info.value.message
    with pytest.raises(BridgeError) as info:
        b.push(doc("forward_walk"), "b1")
    assert info.value.code == "lease_required"
    assert b.acquire_lease(force=True)["operator"] is True
    wait_until(lambda: events(seen_a, "lease_lost"), 2.0, "lease_lost")  # it may come before the reply
    lost = events(seen_a, "lease_lost")[0]
    assert "bob" in lost["by"]
    with pytest.raises(BridgeError) as info:
        a.start()
    assert info.value.code == "lease_required"
    assert a.call("heartbeat")["operator"] is False
    assert b.call("heartbeat")["operator"] is True
    assert "bob" in a.status()["operator"]
    b.release_lease()
    wait_until(lambda: a.status()["operator"] is None, 2.0, "the lease released")
    assert a.acquire_lease()["operator"] is True
    assert events(seen_a, "lease_lost") == [lost]


def test_observers_can_estop_but_not_move_the_robot(bridge, clients):
    op, _ = walking(bridge, clients, applied=False)
    obs = clients("observer")
    for call in (lambda: obs.push(doc("turn_left"), "o1"), obs.start, obs.stop, obs.reset,
                 lambda: obs.disturb([0, 10, 0])):
        with pytest.raises(BridgeError) as info:
            call()
        assert info.value.code == "lease_required"
    assert bridge.engine.state == "walking"
    assert obs.estop()["state"] == "estop"
    wait_until(lambda: bridge.engine.state == "estop", 1.0, "the e-stop")
    with pytest.raises(BridgeError) as info:  # refused by the engine until reset, and answered so
        op.start()
    assert info.value.code == "refused" and info.value.reply["state"] == "estop"
    assert "reset first" in info.value.reply["reasons"][0]
    assert bridge.engine.state == "estop"
    assert op.reset()["state"] == "standing"  # answered once the engine did it
    assert bridge.engine.state == "standing"


# ---------------------------------------------------------------------------- pushes


def test_push_is_applied_acknowledged_and_seen_in_telemetry(bridge, clients):
    op = clients("operator")
    seen = collect(op)
    op.acquire_lease()
    op.subscribe()
    verdict = op.push(doc("forward_walk"), "v1")
    assert verdict["type"] == "accepted" and verdict["version"] == "v1" and verdict["applies"] == "on start"
    assert verdict["summary"]["ok"] and verdict["reasons"] == []
    assert {c["field"] for c in verdict["changes"]} >= {"hip_height", "x_offset"}  # against march_in_place
    wait_until(lambda: op.status()["staged_version"] == "v1", 1.0, "staged (taken at the next tick)")
    mark = op.mark()
    op.start()
    applied = op.wait_for(lambda m: m.get("event") == "applied", 5.0, since=mark)
    assert applied["version"] == "v1"
    applying = events(seen, "applying")[0]
    assert applying["version"] == "v1" and applying["at_phase"] == 0.0
    assert op.status()["applied_version"] == "v1"
    batch = op.wait_for(lambda m: m.get("type") == "telemetry" and m["samples"][-1]["applied_version"] == "v1", 2.0)
    assert batch["samples"][-1]["state"] == "walking"
    assert bridge.push_log[-1]["version"] == "v1" and bridge.push_log[-1]["accepted"]


def test_a_refused_push_leaves_the_running_gait(bridge, clients):
    op, seen = walking(bridge, clients)
    n_applying = len(events(seen, "applying"))
    verdict = op.push(no_sway(), "bad")
    assert verdict["type"] == "refused" and verdict["version"] == "bad"
    assert any("ZMP" in r for r in verdict["reasons"])
    s = op.status()
    assert s["state"] == "walking" and s["applied_version"] == "v1" and s["walking_version"] == "v1"
    assert s["staged_version"] is None
    time.sleep(0.3)
    assert len(events(seen, "applying")) == n_applying
    assert bridge.engine.state == "walking" and bridge.engine.applied_version == "v1"
    bad = op.push({"frequency": "fast"}, "bad2")
    assert bad["type"] == "refused" and bad["errors"]
    assert bridge.engine.applied_version == "v1" and bridge.engine.staged is None


def test_a_push_while_walking_is_staged_for_the_next_boundary(bridge, clients):
    op, seen = walking(bridge, clients, applied=False)
    verdict = op.push(doc("turn_left"), "v2")
    assert verdict["type"] == "accepted" and verdict["applies"] == "at the next cycle boundary"
    wait_until(lambda: [e for e in events(seen, "staged") if e["version"] == "v2"], 2.0, "staged")
    staged = [e for e in events(seen, "staged") if e["version"] == "v2"][0]
    assert staged["applies"] == "at the next cycle boundary"
    assert bridge.engine.state == "walking"


def test_an_applied_event_before_wait_for_is_not_missed(bridge, clients):
    """The event may come between start and wait_for: since=mark finds it anyway."""
    op = clients("operator")
    seen = collect(op)
    op.acquire_lease()
    mark = op.mark()
    assert op.push(doc("forward_walk"), "v1")["type"] == "accepted"
    op.start()
    wait_until(lambda: events(seen, "applied"), 5.0, "applied")  # it is there before the wait
    t0 = time.monotonic()
    got = op.wait_for(lambda m: m.get("event") == "applied" and m.get("version") == "v1", 2.0, since=mark)
    assert got == events(seen, "applied")[0] and time.monotonic() - t0 < 0.1


# ---------------------------------------------------------------------------- telemetry


def test_telemetry_batches_are_sent_at_25_hz(bridge, clients):
    """Absolute deadlines on the loop's clock. The times are taken where the pump sends (on the
    bridge's loop): the receiving thread of a client in this same process gets the batches in
    bunches when the shared machine is busy. The rate is that of the median gap, which a late
    send or a skipped slot (a stalled process) does not move; relative sleeps of 40 ms plus the
    work measured 24.1-24.2 Hz here (23-24 Hz on a busier machine): the tolerance is 0.5 Hz."""
    op = clients("watcher")
    sent = []
    send_text = bridge._send_text

    def spy(client, text):
        if client.name == "watcher" and text.startswith('{"v":1,"type":"telemetry"'):
            sent.append(bridge._loop.time())
        return send_text(client, text)

    bridge._send_text = spy  # the pump looks it up on each send
    batches = []
    op.add_listener(lambda m: batches.append(m) if m.get("type") == "telemetry" else None)
    op.subscribe()
    time.sleep(2.2)
    # enough batches for a median: a loaded machine that stalls this process skips slots
    wait_until(lambda: len(sent) >= 50, 30.0, "50 telemetry batches")
    op.subscribe(False)
    t = np.array(sent)
    assert t[-1] - t[0] > 1.9, f"{len(t)} batches over {t[-1] - t[0]:.2f} s"
    gaps = np.diff(t)
    rate = 1.0 / np.median(gaps)
    assert abs(rate - P.TELEMETRY_HZ) <= 0.5, (f"{rate:.2f} Hz; {len(t)} batches, gaps {gaps.min() * 1e3:.1f}-"
                                               f"{gaps.max() * 1e3:.1f} ms")
    wait_until(lambda: len(batches) >= len(t), 2.0, "every batch sent")  # and the client got them all
    got = batches[:len(t)]
    seqs = [s["seq"] for m in got for s in m["samples"]]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # every tick, none twice
    assert got[-1]["loop"]["ticks"] > 0
    n = len(batches)
    time.sleep(0.2)
    assert len(batches) <= n + 1  # unsubscribed


def test_the_telemetry_pump_skips_missed_slots_rather_than_bursting():
    period = 0.04
    assert next_slot(1.0, 1.001, period) == pytest.approx(1.04)  # on time: the next slot
    assert next_slot(1.0, 1.05, period) == pytest.approx(1.04)  # 10 ms late: that slot, at once
    late = next_slot(1.0, 1.25, period)  # blocked for 6 slots: one batch now, then back on the grid
    assert 1.25 - period < late <= 1.25 and (late - 1.0) / period == pytest.approx(round((late - 1.0) / period))
    assert next_slot(late, 1.25, period) == pytest.approx(late + period)


# ---------------------------------------------------------------------------- bad messages


def test_bad_messages_are_answered_and_change_nothing(bridge, clients):
    op, _ = walking(bridge, clients, applied=False)
    raw = Raw(bridge.url).login()
    before = (bridge.engine.state, bridge.engine.applied_version, bridge.engine.staged, bridge.operator,
              len(bridge.push_log))
    big = json.dumps({"v": 1, "type": "push", "id": 31, "version": "big", "params": {"pad": "a" * P.MAX_MESSAGE_BYTES}})
    raw.send(big)
    e = raw.answer(31)
    assert e["type"] == "error" and e["code"] == "too_big"
    raw.send("{not json")
    assert raw.answer(None)["code"] == "malformed"
    raw.send("[" * 100_000)  # within the size limit, deeper than the decoder's stack
    assert raw.answer(None)["code"] == "malformed"
    raw.send("[1, 2]")
    assert raw.answer(None)["code"] == "malformed"
    raw.send(json.dumps({"v": 1, "type": "launch", "id": 32}))
    assert raw.answer(32)["code"] == "unknown_type"
    raw.send(json.dumps({"v": 7, "type": "status", "id": 33}))
    assert raw.answer(33)["field"] == "v"
    raw.send(json.dumps({"v": 1, "type": "lease", "id": 34, "action": "grab"}))
    assert raw.answer(34)["field"] == "action"
    raw.send('{"v": 1, "type": "disturb", "id": 35, "impulse_n_s": [NaN, 0, 0]}')
    assert raw.answer(None)["code"] == "malformed"  # JSON has no NaN
    assert raw.call("status", id_=36)["status"]["state"] == "walking"  # still connected
    after = (bridge.engine.state, bridge.engine.applied_version, bridge.engine.staged, bridge.operator,
             len(bridge.push_log))
    assert after == before
    raw.close()


def test_an_internal_error_is_answered_logged_and_the_connection_kept(bridge, clients, monkeypatch, caplog):
    op, _ = walking(bridge, clients, applied=False)
    raw = Raw(bridge.url).login()
    before = (bridge.engine.state, bridge.engine.staged, bridge.operator, len(bridge.push_log))
    status = bridge.engine.status
    failures = []

    def status_failing_once():
        if not failures:
            failures.append(1)
            raise RuntimeError("status exploded")
        return status()

    monkeypatch.setattr(bridge.engine, "status", status_failing_once)
    with caplog.at_level("ERROR", logger="gaitdeck.bridge"):
        e = raw.call("status", id_=40)
    assert e == {"v": 1, "type": "error", "re": 40, "code": "internal", "field": None,
                 "message": "internal error handling status: RuntimeError: status exploded (logged on the bridge)"}
    assert set(e) == set(P.error("x", "y"))  # the shape of every other error
    logged = [r for r in caplog.records if "status exploded" in str(r.exc_info and r.exc_info[1])]
    assert logged and logged[0].exc_info[2] is not None  # with its traceback
    assert raw.call("status", id_=41)["status"]["state"] == "walking"  # the same connection goes on
    assert op.status()["state"] == "walking"
    assert (bridge.engine.state, bridge.engine.staged, bridge.operator, len(bridge.push_log)) == before
    raw.close()


def test_an_internal_error_while_parsing_is_answered_too(bridge, monkeypatch):
    raw = Raw(bridge.url).login()
    parse, failures = P.parse, []

    def parse_failing_once(text):
        if not failures:
            failures.append(1)
            raise RecursionError("parser exploded")
        return parse(text)

    monkeypatch.setattr(P, "parse", parse_failing_once)
    raw.send(json.dumps({"v": 1, "type": "status", "id": 50}))
    e = raw.answer(None)  # no id: the message was never read
    assert e["code"] == "internal" and "RecursionError: parser exploded" in e["message"]
    assert raw.call("status", id_=51)["status"]["state"] == "standing"
    raw.close()


def test_client_gets_the_too_big_error_not_a_timeout(bridge, clients):
    op = clients("operator")
    op.acquire_lease()
    t0 = time.monotonic()
    with pytest.raises(BridgeError) as info:
        op.push({"pad": "a" * P.MAX_MESSAGE_BYTES}, "big")
    assert info.value.code == "too_big" and time.monotonic() - t0 < 2.0


# ---------------------------------------------------------------------------- the watchdog over the link


def test_losing_the_operator_stands_the_robot(bridge, clients):
    op, _ = walking(bridge, clients)
    obs = clients("observer")
    seen = collect(obs)
    period = 1.0 / get_preset("forward_walk").frequency
    rate = bridge.engine.config.rate_hz
    op.close()  # the dashboard is gone: no more heartbeats
    obs.wait_for(lambda m: m.get("event") == "standing", 0.5 + period + 10.0)
    watchdog, standing = events(seen, "watchdog")[-1], events(seen, "standing")[-1]
    # (when the watchdog trips, on the real clock, is test_engine's, with a fake clock) the stand-down is on the gait's clock (a late tick slows the gait, never skips it): at
    # most half a cycle to the next step boundary, then the stand ramp (RAMP cycles)
    assert standing["tick"] - watchdog["tick"] <= (0.5 + RAMP) * period * rate + 2
    assert standing["reason"] == "heartbeat lost"
    assert bridge.operator is None and bridge.engine.state == "standing"


# ---------------------------------------------------------------------------- found bugs, fixed


def test_a_push_during_an_estop_is_not_reported_accepted(bridge, clients):
    op = clients("operator")
    op.acquire_lease()
    op.estop()
    wait_until(lambda: bridge.engine.state == "estop", 1.0)
    verdict = op.push(doc("forward_walk"), "v1")
    time.sleep(0.05)
    assert verdict["type"] != "accepted" or bridge.engine.status()["staged_version"] == "v1"


def test_pushes_are_checked_with_the_engines_ramp(profile):
    backend = IdealBackend()
    b = Bridge(backend, profile, TOKEN, get_preset("march_in_place"), port=0,
               engine_config=EngineConfig(ramp_cycles=0.02, entry_cycles=0.0))  # a ramp far too fast for the servos
    b.start()
    try:
        with BridgeClient(b.url, TOKEN) as c:
            c.acquire_lease()
            verdict = c.push(doc("side_step_left"), "v1")
    finally:
        b.stop()
    assert verdict["type"] == "refused"


def test_heartbeats_and_an_estop_do_not_wait_behind_a_push(bridge, clients, held_validation):
    """The operator's heartbeats feed the watchdog while its own push is validated (they queued
    behind it: after 0.5 s the robot stood), and its status and e-stop are answered while the
    check still runs (the gate is closed: an answer that waited for the push would never come)."""
    op, seen = walking(bridge, clients, applied=False)
    pushed = []
    pusher = threading.Thread(target=lambda: pushed.append(op.push(doc("turn_left"), "v2")))
    held_validation.hold()
    pusher.start()
    held_validation.wait_started()
    time.sleep(0.7)  # longer than the watchdog's 0.5 s: only heartbeats keep the robot walking
    assert pusher.is_alive()
    assert bridge.engine.state == "walking" and not events(seen, "watchdog")
    assert op.status()["state"] == "walking"
    assert op.estop()["state"] == "estop"
    assert pusher.is_alive()
    wait_until(lambda: bridge.engine.state == "estop", 1.0, "the e-stop")
    held_validation.open()
    pusher.join(5.0)
    assert pushed and pushed[0]["version"] == "v2"
    # the answer is what the engine did: an e-stop during the check means the set was not staged
    assert pushed[0]["type"] == "refused" and "estop" in pushed[0]["reasons"][0], pushed[0]
    assert pushed[0]["code"] == "robot_state"  # the robot's state, not the set: a 409 for the dashboard
    assert bridge.engine.staged is None and bridge.walk_params.frequency == get_preset("forward_walk").frequency


def test_a_lease_taken_during_the_check_refuses_the_push(bridge, clients, held_validation):
    op = clients("operator")
    op.acquire_lease()
    pushed = []
    pusher = threading.Thread(target=lambda: pushed.append(op.push(doc("forward_walk"), "v1")))
    held_validation.hold()
    pusher.start()
    held_validation.wait_started()
    clients("other").acquire_lease(force=True)
    held_validation.open()
    pusher.join(5.0)
    assert pushed[0]["type"] == "refused" and "lease went to other" in pushed[0]["reasons"][0], pushed[0]
    assert pushed[0]["code"] == "lease"
    assert bridge.engine.staged is None


def test_an_accepted_push_is_staged_when_answered(bridge, clients):
    op = clients("operator")
    op.acquire_lease()
    v = op.push(doc("forward_walk"), "v1")
    assert v["type"] == "accepted" and v["applies"] == "on start"
    assert bridge.engine.staged is not None and bridge.engine.staged.gait.version == "v1"  # no window


def test_a_push_the_engine_does_not_take_is_refused_and_never_staged(bridge, clients, monkeypatch):
    import gaitdeck.hardware.bridge as bridge_module

    monkeypatch.setattr(bridge_module, "STAGE_TIMEOUT_S", 0.3)
    op = clients("operator")
    op.acquire_lease()
    bridge.engine.loop.stop(2.0)  # the engine loop stops taking commands
    v = op.push(doc("forward_walk"), "v1")
    assert v["type"] == "refused" and "did not take the set" in v["reasons"][0] and v["code"] == "engine_timeout"
    bridge.engine.tick()  # it comes back: the stale stage is dropped, not walked
    assert bridge.engine.staged is None


def test_a_start_with_nothing_pushed_is_answered_refused_with_the_reason(bridge, clients):
    op = clients("operator")
    seen = collect(op)
    op.acquire_lease()
    with pytest.raises(BridgeError) as info:
        op.start()
    e = info.value
    assert e.code == "refused" and e.field == "type" and e.reply["state"] == "standing"
    assert e.reply["reasons"] == ["no parameter set pushed yet: push one first"]
    assert e.message == "start refused: no parameter set pushed yet: push one first"
    wait_until(lambda: events(seen, "refused"), 2.0, "the refused event for the other clients")
    assert events(seen, "refused")[0]["command"] == "start" and bridge.engine.state == "standing"


def test_start_stop_and_reset_answer_with_the_state_the_engine_left(bridge, clients):
    op = clients("operator")
    op.acquire_lease()
    assert op.push(doc("forward_walk"), "v1")["type"] == "accepted"
    started = op.start()
    assert started["state"] == "walking" and started["detail"] == "walking v1"
    assert op.start()["detail"] == "walking already"
    stopped = op.stop()
    assert stopped["state"] == "walking" and stopped["detail"].startswith("stopping")
    with pytest.raises(BridgeError) as info:  # a start now would be ignored by the stand-down
        op.start()
    assert info.value.code == "refused" and "once it stands" in info.value.reply["reasons"][0]
    assert op.reset()["detail"] == "nothing to reset (walking)"


def test_a_refused_push_says_whether_the_set_or_the_robots_state_was_at_fault(bridge, clients):
    op = clients("operator")
    op.acquire_lease()
    bad = get_preset("forward_walk").model_dump(mode="json")
    bad["x"]["terms"][0]["amplitude"] = 0.2  # far outside the support polygon
    assert op.push(bad, "bad")["code"] == "invalid"
    op.estop()
    wait_until(lambda: bridge.engine.state == "estop", 2.0, "the e-stop")
    v = op.push(doc("forward_walk"), "v2")
    assert v["type"] == "refused" and v["code"] == "robot_state" and "reset first" in v["reasons"][0]


def test_a_command_the_engine_does_not_take_is_answered_and_never_carried_out(bridge, clients, monkeypatch):
    import gaitdeck.hardware.bridge as bridge_module

    monkeypatch.setattr(bridge_module, "STAGE_TIMEOUT_S", 0.3)
    op = clients("operator")
    op.acquire_lease()
    assert op.push(doc("forward_walk"), "v1")["type"] == "accepted"
    bridge.engine.loop.stop(2.0)  # the engine loop stops taking commands
    with pytest.raises(BridgeError) as info:
        op.start()
    assert info.value.code == "engine_timeout" and "did not take the start within 0.3 s" in info.value.message
    bridge.engine.tick()  # it comes back: the start it was not seen to take does not walk
    assert bridge.engine.state == "standing"


def test_a_push_without_the_lease_is_refused_with_its_holder(bridge, clients):
    holder = clients("holder")
    holder.acquire_lease()
    other = clients("other")
    with pytest.raises(BridgeError) as info:
        other.push(doc("forward_walk"), "v1")
    assert info.value.code == "lease_required" and "held by holder#" in info.value.message
    with pytest.raises(BridgeError) as info:
        other.acquire_lease()
    assert info.value.code == "lease_held" and "holder#" in info.value.message


def test_every_error_code_the_bridge_sends_is_documented():
    """protocol.ERROR_CODES is the table the README copies: a code sent and not listed is a bug."""
    import ast
    import inspect

    import gaitdeck.hardware.bridge as bridge_module

    sent = set()
    for module in (bridge_module, P):
        for node in ast.walk(ast.parse(inspect.getsource(module))):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) in (
                    "ProtocolError", "error") and node.args and isinstance(node.args[0], ast.Constant):
                sent.add(node.args[0].value)
    assert sent and sent <= set(P.ERROR_CODES), sent - set(P.ERROR_CODES)


def test_what_follows_a_push_waits_for_its_verdict(bridge, held_validation):
    """Only estop, heartbeat, status and subscribe overtake a push: a start sent right after it
    starts the pushed set, and the answers come in that order."""
    raw = Raw(bridge.url).login()
    raw.call("lease", id_=3, action="acquire")
    held_validation.hold()
    raw.send(json.dumps({"v": 1, "type": "push", "id": 10, "version": "v1", "params": doc("forward_walk")}))
    raw.send(json.dumps({"v": 1, "type": "start", "id": 11}))
    raw.send(json.dumps({"v": 1, "type": "status", "id": 12}))
    held_validation.wait_started()
    held_validation.open()
    answers = []
    deadline = time.monotonic() + 5.0
    while len(answers) < 3:
        m = json.loads(raw.ws.recv(timeout=max(0.01, deadline - time.monotonic())))
        if m.get("re") in (10, 11, 12):
            answers.append(m)
    assert [m["re"] for m in answers] == [10, 11, 12]  # the status waited behind the start, the start behind the push
    assert answers[0]["type"] == "accepted"
    wait_until(lambda: bridge.engine.status()["walking_version"] == "v1", 2.0, "the pushed set walked")
    raw.close()


def test_the_telemetry_pump_survives_an_error(bridge, clients, monkeypatch, caplog):
    """One failing batch is logged and dropped; telemetry stopped for good, silently, before."""
    op = clients("watcher")
    batches = []
    op.add_listener(lambda m: batches.append(m) if m.get("type") == "telemetry" else None)
    stats, failed = bridge.loop_stats, []

    def failing_once():
        if not failed:
            failed.append(1)
            raise RuntimeError("stats exploded")
        return stats()

    monkeypatch.setattr(bridge, "loop_stats", failing_once)
    with caplog.at_level("ERROR", logger="gaitdeck.bridge"):
        op.subscribe()
        wait_until(lambda: len(batches) >= 5, 2.0, "telemetry after the failure")
    assert failed and any("telemetry batch" in r.getMessage() and r.exc_info for r in caplog.records)
    seqs = [s["seq"] for m in batches[1:] for s in m["samples"]]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # every tick after it


def test_loop_stats_read_only_the_last_ticks(bridge):
    """The engine keeps 200 000 lateness values (33 min at 100 Hz); walking all of them for each
    telemetry batch took 6 ms of the server loop 25 times a second."""
    from collections import deque

    class NoFullWalk(deque):
        def __iter__(self):
            raise AssertionError("walked all of lateness_s")

    late = NoFullWalk(np.linspace(0.0, 2e-3, 200_000), maxlen=200_000)
    bridge.engine.loop.lateness_s = late
    stats = bridge.loop_stats()
    last = np.linspace(0.0, 2e-3, 200_000)[-1000:]
    assert stats["late_p50_ms"] == pytest.approx(np.median(last) * 1e3)
    assert stats["late_p99_ms"] == pytest.approx(np.percentile(last, 99) * 1e3)
    assert stats["late_max_ms"] == pytest.approx(2.0)


# ---------------------------------------------------------------------------- life cycle


def test_stopping_the_bridge_stands_the_robot_first(profile):
    backend = IdealBackend()
    b = Bridge(backend, profile, TOKEN, get_preset("march_in_place"), port=0,
               engine_config=EngineConfig(ramp_cycles=RAMP, entry_cycles=0.0))
    b.start()
    with BridgeClient(b.url, TOKEN) as c:
        c.acquire_lease()
        assert c.push(doc("forward_walk"), "v1")["type"] == "accepted"
        c.start()
        wait_until(lambda: b.engine.state == "walking", 2.0, "walking")
        b.stop()
    assert backend.closed and b.engine.state == "closed"
    states = [s["state"] for s in b.engine.telemetry]
    assert states[-1] == "standing"  # the last tick before closing: standing, not cut mid-step
    last = backend.goals[-1]
    stand, _ = joint_goals(profile, hip_y_of(profile), (CompiledGait.of(stand_params(get_preset("forward_walk"))),),
                           np.ones((1, 1)), np.zeros(1))
    np.testing.assert_allclose(last, stand[:, 0], atol=1e-12)


def test_a_busy_port_is_reported(bridge, profile):
    other = Bridge(IdealBackend(), profile, TOKEN, get_preset("march_in_place"), port=bridge.port)
    with pytest.raises(OSError) as info:
        other.start()
    assert f":{bridge.port}" in str(info.value)
    assert other.engine.state == "closed"


# ---------------------------------------------------------------------------- unauthenticated connections


@pytest.fixture
def short_auth_timeout(monkeypatch):
    from gaitdeck.hardware import bridge as bridge_module

    monkeypatch.setattr(bridge_module, "AUTH_TIMEOUT_S", 0.3)
    return 0.3


def closed_within(raw, timeout_s):
    """The close frame the bridge sent within ``timeout_s`` (anything else it sent is skipped)."""
    deadline = time.monotonic() + timeout_s
    with pytest.raises(ConnectionClosed) as info:
        while True:
            raw.ws.recv(timeout=max(0.01, deadline - time.monotonic()))
    return info.value.rcvd


@pytest.mark.parametrize("says", ["nothing", "hello", "a wrong token"])
def test_a_connection_that_does_not_authenticate_in_time_is_closed(bridge, short_auth_timeout, says):
    """Anything on the robot's network could hold a bridge's connections open for ever (nothing
    read Client.last_seen): without auth within AUTH_TIMEOUT_S it is closed with 1008."""
    raw = Raw(bridge.url)
    if says != "nothing":
        raw.call("hello", protocol=1)
    if says == "a wrong token":
        assert raw.call("auth", id_=2, token="not-the-token-at-all")["code"] == "auth"
    t0 = time.monotonic()
    rcvd = closed_within(raw, 3.0)
    assert rcvd is not None and rcvd.code == 1008 and "authenticate" in rcvd.reason, rcvd
    assert time.monotonic() - t0 < 1.5
    wait_until(lambda: len(bridge.clients) == 0, 2.0, "the client forgotten")


def test_an_authenticated_observer_is_not_closed(bridge, short_auth_timeout):
    raw = Raw(bridge.url).login()
    time.sleep(3 * short_auth_timeout)
    assert raw.call("status", id_=3)["status"]["state"] == "standing"
    assert len(bridge.clients) == 1
    raw.close()


# ---------------------------------------------------------------------------- the safety thresholds in the status


def test_the_status_carries_the_bridges_safety_thresholds(bridge, clients):
    """So a dashboard shows the bridge's minimum ZMP margin (--min-margin), not a hard-coded 5 mm."""
    op = clients("operator")
    expected = {"min_zmp_margin_m": 0.005, "ramp_cycles": RAMP, "stand_ramp_cycles": 0.5, "entry_cycles": 0.0,
                "gate": "analytic", "gate_rule": "analytic: refused on any analytic error"}
    assert op.last_status["safety"] == expected  # in the auth answer's status
    assert op.status()["safety"] == expected


def test_the_status_reports_the_configured_minimum_margin(profile):
    b = Bridge(IdealBackend(), profile, TOKEN, get_preset("march_in_place"), port=0,
               engine_config=EngineConfig(ramp_cycles=1.0, stand_ramp_cycles=0.5, entry_cycles=1.5),
               safety=SafetyConfig(min_zmp_margin_m=0.003))
    safety = b.status()["safety"]
    assert safety == {"min_zmp_margin_m": 0.003, "ramp_cycles": 1.0, "stand_ramp_cycles": 0.5, "entry_cycles": 1.5,
                      "gate": "analytic", "gate_rule": "analytic: refused on any analytic error"}
    assert P.dumps({"safety": safety})  # plain numbers on the wire
    physics = Bridge(IdealBackend(), profile, TOKEN, get_preset("march_in_place"), port=0,
                     safety=SafetyConfig(gate="physics")).status()["safety"]
    assert physics["gate"] == "physics" and "walks robustly in physics" in physics["gate_rule"]


def test_stop_twice_is_harmless(profile):
    b = Bridge(IdealBackend(), profile, TOKEN, get_preset("march_in_place"), port=0)
    b.start()
    b.stop()
    b.stop()  # raised "Event loop is closed"
    assert b.engine.state == "closed"


def test_unauthenticated_connections_are_not_counted_as_clients(bridge, clients):
    op = clients("operator")
    stranger = Raw(bridge.url)  # connected, never authenticates
    try:
        wait_until(lambda: bridge.status()["connections"] == 2, 2.0, "the second connection")
        assert op.status()["clients"] == 1
        stranger.login()
        assert op.status()["clients"] == 2
    finally:
        stranger.close()


# ---------------------------------------------------------------------------- admission and limits


def test_a_large_frame_before_authentication_closes_the_connection_unread(bridge):
    from gaitdeck.hardware.admission import PREAUTH_MAX_BYTES

    raw = Raw(bridge.url)
    assert raw.call("hello", protocol=1)["type"] == "hello"
    raw.send(json.dumps({"v": 1, "type": "auth", "id": 2, "token": "x" * (PREAUTH_MAX_BYTES + 10)}))
    with pytest.raises(ConnectionClosed) as info:
        raw.answer(2)
    assert info.value.rcvd is not None and info.value.rcvd.code == 1009  # message too big
    ok = Raw(bridge.url).login()  # after auth the full limit holds: a push of a few kB goes through
    ok.call("lease", id_=3, action="acquire")
    assert ok.call("push", id_=4, version="v1", params=doc("forward_walk"))["type"] == "accepted"
    ok.close()


@pytest.mark.parametrize("compression", ["deflate", None])
def test_a_client_sending_on_after_its_frame_was_refused_is_cut_within_a_second(bridge, compression):
    """An unauthenticated client that sends 1 MB frames (1 kB deflated) without reading is
    refused at its first frame (1009), then cut within PREAUTH_CLOSE_TIMEOUT_S: before, the
    bridge read on until the authentication deadline closed it 10 s later (2-3 GB)."""
    import asyncio

    import websockets

    from gaitdeck.hardware.listener import PREAUTH_CLOSE_TIMEOUT_S

    frame = json.dumps({"v": 1, "type": "hello", "protocol": 1, "pad": "x" * 1_000_000})

    async def flood():
        sent = 0
        async with websockets.connect(bridge.url, max_size=None, compression=compression) as ws:
            t0 = time.monotonic()
            try:
                while time.monotonic() - t0 < 8.0:
                    await ws.send(frame)  # never yields to the reader while the socket takes it
                    sent += 1
            except (ConnectionClosed, OSError, AttributeError):  # AttributeError: websockets 16 on a cut socket
                pass
            return time.monotonic() - t0, sent, ws.close_code

    took_s, sent, _ = asyncio.run(flood())
    assert took_s < PREAUTH_CLOSE_TIMEOUT_S + 2.0, f"cut after {took_s:.1f} s ({sent} frames of 1 MB sent)"
    Raw(bridge.url).login().close()  # the bridge goes on serving


def test_connections_over_the_unauthenticated_cap_are_refused_before_the_handshake(bridge):
    from websockets.exceptions import InvalidStatus

    from gaitdeck.hardware.admission import MAX_UNAUTHENTICATED_PER_PEER

    idle = [connect(bridge.url) for _ in range(MAX_UNAUTHENTICATED_PER_PEER)]
    try:
        wait_until(lambda: len(bridge.clients) == MAX_UNAUTHENTICATED_PER_PEER, 5.0, "the idle connections")
        with pytest.raises(InvalidStatus) as info:
            connect(bridge.url)
        assert info.value.response.status_code == 503
        assert b"from this address that have not authenticated" in info.value.response.body
        assert bridge.refused_connections == 1
    finally:
        for ws in idle:
            ws.close()
    wait_until(lambda: len(bridge.clients) == 0, 5.0, "the idle ones gone")
    Raw(bridge.url).login().close()  # room again


def test_a_connection_flood_over_the_caps_is_reset_at_accept_beyond_the_polite_answers(bridge):
    """Over the caps, the first refusals of a second are answered 503; the rest of a flood is
    reset as soon as it is accepted, its request unread, and the bridge goes on serving."""
    from websockets.exceptions import InvalidStatus

    from gaitdeck.hardware.admission import MAX_UNAUTHENTICATED_PER_PEER
    from gaitdeck.hardware.bridge import POLITE_REFUSALS_PER_S

    idle = [connect(bridge.url) for _ in range(MAX_UNAUTHENTICATED_PER_PEER)]
    answered, reset = 0, 0
    try:
        wait_until(lambda: len(bridge.clients) == MAX_UNAUTHENTICATED_PER_PEER, 5.0, "the idle connections")
        t0 = time.monotonic()
        for _ in range(POLITE_REFUSALS_PER_S + 20):
            try:
                connect(bridge.url, open_timeout=5).close()
            except InvalidStatus as e:
                assert e.response.status_code == 503
                answered += 1
            except Exception:  # noqa: BLE001 - reset before any answer (the client's error varies)
                reset += 1
        within_a_second = time.monotonic() - t0 < 1.0
    finally:
        for ws in idle:
            ws.close()
    if within_a_second:  # one window: exactly the polite share answered
        assert answered == POLITE_REFUSALS_PER_S and reset == 20, (answered, reset)
    else:  # a loaded machine spread the attempts over more windows: some more were answered
        assert answered >= POLITE_REFUSALS_PER_S and answered + reset == POLITE_REFUSALS_PER_S + 20
    assert bridge.reset_connections == reset
    wait_until(lambda: len(bridge.clients) == 0, 5.0, "the idle ones gone")
    Raw(bridge.url).login().close()  # room again


def test_wrong_tokens_are_counted_per_address_across_reconnects(bridge):
    bridge.peer_failures.max_failures = 2
    answers = []
    for _ in range(3):  # 3 wrong tokens close a connection; the count goes on in the next one
        raw = Raw(bridge.url)
        raw.call("hello", protocol=1)
        answers.append(raw.call("auth", id_=2, token="wrong-" + "x" * 30))
        raw.close()
    assert [a["message"] for a in answers[:2]] == ["wrong token"] * 2
    assert answers[2]["message"].startswith("too many wrong tokens from 127.0.0.1; try again in")
    raw = Raw(bridge.url)  # now even the right token waits: guesses are not checked
    raw.call("hello", protocol=1)
    assert raw.call("auth", id_=2, token=TOKEN)["code"] == "auth"
    raw.close()
    bridge.peer_failures = type(bridge.peer_failures)()
    Raw(bridge.url).login().close()


def test_an_observers_flood_is_dropped_unread_while_the_operator_walks(bridge, clients):
    op, seen = walking(bridge, clients)
    from gaitdeck.hardware.admission import RateLimit

    flood = Raw(bridge.url).login()
    t0 = time.monotonic()
    for i in range(300):
        flood.send(json.dumps({"v": 1, "type": "status", "id": 100 + i}))
    flood.send(json.dumps({"v": 1, "type": "estop", "id": 999}))  # an e-stop is never limited
    assert flood.answer(999)["state"] == "estop"
    read_s = time.monotonic() - t0  # the bridge read them all within this (longer on a loaded machine)
    answered = [m for m in flood.unasked if m.get("type") == "status" and 100 <= (m.get("re") or 0) < 400]
    limited = [m for m in flood.unasked if m.get("code") == "rate_limited"]
    bucket = RateLimit()
    # the burst (less hello and auth), and at most what the rate refilled while they were read
    assert bucket.burst - 10 <= len(answered) <= bucket.burst + bucket.rate_hz * read_s, (len(answered), read_s)
    assert len(limited) == 1 and limited[0]["re"] is None and "dropped unanswered" in limited[0]["message"]
    flood.close()
    assert not events(seen, "watchdog") and not events(seen, "standing") or bridge.engine.state == "estop"


def test_a_client_that_keeps_flooding_is_closed(bridge, caplog):
    flood = Raw(bridge.url).login()
    deadline = time.monotonic() + 20.0
    with pytest.raises(ConnectionClosed) as info:
        while time.monotonic() < deadline:  # as fast as this client can: far over ten times the rate
            for i in range(100):
                flood.send(json.dumps({"v": 1, "type": "status", "id": 100 + i}))
        flood.answer(10**6, timeout_s=5.0)
    # the close frame may be lost while this client is still writing: the bridge's word is its log
    assert info.value.rcvd is None or info.value.rcvd.code == 1008
    wait_until(lambda: len(bridge.clients) == 0, 10.0, "the flooder closed")
    assert any("a request flood" in r.getMessage() for r in caplog.records)
