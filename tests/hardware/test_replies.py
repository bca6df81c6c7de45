"""The bridge's messages against their models (hardware/replies.py): what a real bridge sends
in a whole session reads, and a message off its model is refused naming the field."""

from __future__ import annotations

import json
import time

import pytest

from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware import replies as R
from gaitdeck.hardware.client import BridgeClient, BridgeError
from tests.support.quick_bridge import quick_bridge
from tests.support.waiting import wait_until

TOKEN = "T0ken-for-the-replies-tests-0123456789abc"


class Recording(BridgeClient):
    """A client that keeps every frame the bridge sent, as it came."""

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.frames: list[dict] = []

    def _decode(self, raw):  # noqa: D102 - the receiver's decoder, recording
        msg = BridgeClient._decode(raw)
        self.frames.append(json.loads(json.dumps(msg)))
        return msg


def test_every_message_of_a_bridge_session_reads_with_its_model(profile):
    b = quick_bridge(profile, TOKEN)
    b.start()
    try:
        with Recording(b.url, TOKEN, name="operator") as op, BridgeClient(b.url, TOKEN, name="other") as other:
            op.acquire_lease()
            op.subscribe()
            walk = get_preset("forward_walk").model_dump(mode="json")
            assert op.push(walk, "v1")["type"] == "accepted"
            assert op.push({**walk, "frequency": 9.0}, "v2")["type"] == "refused"
            op.start()
            op.wait_for(lambda m: m.get("event") == "applied", 10.0)
            op.stop()
            with pytest.raises(BridgeError) as refused:
                op.start()  # while stopping
            assert refused.value.code == "refused"
            op.wait_for(lambda m: m.get("event") == "standing", 10.0)
            other.acquire_lease(force=True)  # op is told: lease_lost
            wait_until(lambda: any(f.get("event") == "lease_lost" for f in op.frames), 2.0, "lease_lost")
            op.estop()
            op.status()
            with pytest.raises(BridgeError):
                op.call("reset")  # no lease any more: an error answer
            time.sleep(0.1)
        types = {f["type"] for f in op.frames}
        assert {"hello", "ok", "error", "accepted", "refused", "status", "event", "telemetry"} <= types
        for f in op.frames:
            R.read(f)  # raises ReplyError naming the field
            if f["type"] == "telemetry":
                assert f["samples"] and all(R.sample_problem(s) is None for s in f["samples"])
        events = {f["event"] for f in op.frames if f["type"] == "event"}
        assert {"staged", "walking", "applying", "applied", "stopping", "standing", "lease_lost", "estop"} <= events
    finally:
        b.stop()


@pytest.mark.parametrize("message, field", [
    ({"v": 1, "type": "hello", "protocol": "1", "bridge": "x", "profile": "p", "rate_hz": 100}, "protocol"),
    ({"v": 1, "type": "ok", "authenticated": True, "status": {"state": 3}}, "status.state"),
    ({"v": 1, "type": "error", "message": "no code"}, "code"),
    ({"v": 1, "type": "accepted", "accepted": True, "version": "v", "reasons": "none"}, "reasons"),
    ({"v": 1, "type": "status", "status": {"state": "walking", "safety": {"min_zmp_margin_m": float("nan"),
      "ramp_cycles": 2, "stand_ramp_cycles": 0.5, "entry_cycles": 2}}}, "status.safety.min_zmp_margin_m"),
    ({"v": 1, "type": "event", "event": "applied", "tick": -1}, "tick"),
    ({"v": 1, "type": "telemetry", "samples": {}, "loop": {"ticks": 3}}, "samples"),
    ({"v": 1, "type": "telemetry", "samples": [], "loop": {"ticks": 3, "late_p99_ms": "slow"}}, "loop.late_p99_ms"),
    ({"v": 2, "type": "ok"}, "v"),
])
def test_a_message_off_its_model_is_refused_naming_the_field(message, field):
    with pytest.raises(R.ReplyError) as info:
        R.read(message)
    assert info.value.field == field


def test_a_newer_bridge_s_fields_and_types_pass():
    assert R.read({"v": 1, "type": "ok", "re": 4, "operator": True, "new_field": [1]})["new_field"] == [1]
    assert R.read({"v": 1, "type": "something_new", "x": object()})["type"] == "something_new"


def test_wire_sends_what_was_set_and_nothing_else():
    assert R.wire(R.Ok(re=3, operator=True)) == {"v": 1, "type": "ok", "re": 3, "operator": True}
    assert R.wire(R.ErrorReply(code="auth", message="wrong token", field=None)) == {
        "v": 1, "type": "error", "code": "auth", "message": "wrong token", "field": None}
