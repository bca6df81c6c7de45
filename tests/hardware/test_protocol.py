"""The bridge's wire protocol (hardware/protocol.py): what parses, and how everything else is refused.

``parse`` is pure: a refused message raises :class:`ProtocolError` (code, field, the id to
answer) and builds nothing. That it changes nothing on the bridge is checked in test_bridge.py.
"""

import json

import numpy as np
import pytest

from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware import protocol as P
from gaitdeck.hardware.protocol import MAX_MESSAGE_BYTES, MESSAGE_TYPES, ProtocolError, dumps, error, parse


def msg(type_, **fields):
    return json.dumps({"v": 1, "type": type_, "id": 7, **fields})


def refused(raw) -> ProtocolError:
    with pytest.raises(ProtocolError) as info:
        parse(raw)
    return info.value


VALID = {
    "hello": {"protocol": 1, "client": "dashboard"},
    "auth": {"token": "t" * 43},
    "lease": {"action": "acquire", "force": True},
    "push": {"version": "v1.2:a+b-c_d", "params": get_preset("forward_walk").model_dump(mode="json")},
    "start": {}, "stop": {}, "reset": {}, "estop": {}, "heartbeat": {}, "status": {},
    "disturb": {"impulse_n_s": [0.0, 15, -2.5]},
    "subscribe": {"telemetry": False},
}


def test_every_message_type_parses():
    assert set(VALID) == set(MESSAGE_TYPES)
    for type_, fields in VALID.items():
        m = parse(msg(type_, **fields))
        assert m.type == type_ and m.v == 1 and m.id == 7
        for k, v in fields.items():
            got = getattr(m, k)
            assert (list(got) if isinstance(got, tuple) else got) == v, (type_, k)


def test_defaults_and_ids():
    assert parse('{"v": 1, "type": "lease", "action": "release"}').force is False
    assert parse('{"v": 1, "type": "subscribe"}').telemetry is True
    assert parse('{"v": 1, "type": "status"}').id is None
    assert parse('{"v": 1, "type": "status", "id": "abc"}').id == "abc"
    assert parse(b'{"v": 1, "type": "status", "id": 3}').id == 3  # binary frames of UTF-8 JSON


@pytest.mark.parametrize("raw", ['{"v": 1, "type": "status"', "not json", "", "{'v': 1}", '{"v": 1}{"v": 1}'])
def test_malformed_json(raw):
    e = refused(raw)
    assert e.code == "malformed" and e.re is None
    assert e.to_message() == {"v": 1, "type": "error", "re": None, "code": "malformed", "message": e.message,
                              "field": None}


@pytest.mark.parametrize("raw", ["[]", "[1, 2]", "1", '"status"', "null", "true"])
def test_not_an_object(raw):
    e = refused(raw)
    assert e.code == "malformed" and "object" in e.message


def test_undecodable_binary_frame():
    assert refused(b"\xff\xfe{}").code == "malformed"


def test_deeply_nested_json_is_malformed_not_a_crash():
    assert refused("[" * 100_000).code == "malformed"
    assert refused('{"v": 1, "type": "push", "version": "a", "params": ' + '{"a": ' * 20_000 + "1" + "}" * 20_001).code \
        == "malformed"


@pytest.mark.parametrize("value", ["NaN", "Infinity", "-Infinity"])
def test_nan_and_infinity_are_not_json(value):
    e = refused('{"v": 1, "type": "disturb", "id": 4, "impulse_n_s": [%s, 0, 0]}' % value)
    assert e.code == "malformed"


def test_a_key_given_twice_is_malformed_not_resolved_to_the_last():
    """A status that a naive reader would take for an e-stop (json keeps the last key)."""
    e = refused('{"type": "status", "v": 1, "id": 3, "type": "estop"}')
    assert e.code == "malformed" and e.field == "type" and "appears twice" in e.message


def test_errors_quote_a_short_piece_of_the_bad_value():
    for doc in ({"v": ["x" * 1000] * 50, "type": "status"}, {"v": 1, "type": "y" * 100_000}):
        e = refused(json.dumps(doc))
        assert e.code in ("version", "unknown_type") and len(e.message) < 600, len(e.message)


def test_oversized_messages():
    big = msg("push", version="v", params={"pad": "a" * MAX_MESSAGE_BYTES})
    for raw in (big, big.encode()):
        e = refused(raw)
        assert e.code == "too_big" and str(MAX_MESSAGE_BYTES) in e.message
    just = '{"v": 1, "type": "status", "pad": "' + "a" * (MAX_MESSAGE_BYTES - 40) + '"}'
    assert len(just) <= MAX_MESSAGE_BYTES
    assert refused(just).code == "invalid"  # in size, refused for its extra field only


def test_oversized_is_counted_in_bytes_not_characters():
    # 100 k three-byte characters: 300 kB on the wire, under the limit in characters
    raw = json.dumps({"v": 1, "type": "push", "id": 5, "version": "v", "params": {"pad": "\u20ac" * 100_000}},
                     ensure_ascii=False)
    assert len(raw) < MAX_MESSAGE_BYTES < len(raw.encode())
    assert refused(raw).code == "too_big"
    assert refused(raw.encode()).code == "too_big"


def test_oversized_answer_names_the_id_when_it_can():
    """A client waits for the answer to its id: a too-big push must be answered to that id."""
    e = refused(msg("push", version="v", params={"pad": "a" * MAX_MESSAGE_BYTES}))
    assert e.code == "too_big" and e.re == 7


@pytest.mark.parametrize("type_", ["launch", "", None, 5, ["push"], {"a": 1}, "Push"])
def test_unknown_type(type_):
    e = refused(json.dumps({"v": 1, "type": type_, "id": "q"}))
    assert e.code == "unknown_type" and e.field == "type" and e.re == "q"
    for known in ("hello", "push", "estop"):
        assert known in e.message


def test_missing_type():
    assert refused('{"v": 1, "id": 2}').code == "unknown_type"


@pytest.mark.parametrize("v", [2, 0, "1", None, 1.5, True, [1]])
def test_wrong_protocol_version(v):
    e = refused(json.dumps({"v": v, "type": "status", "id": 9}))
    assert e.code == "version" and e.field == "v" and e.re == 9


def test_missing_version():
    e = refused('{"type": "status", "id": 9}')
    assert e.code == "version" and e.field == "v"


@pytest.mark.parametrize("type_, fields, field", [
    ("push", {"version": "has space", "params": {}}, "version"),
    ("push", {"version": "", "params": {}}, "version"),
    ("push", {"version": "x" * 65, "params": {}}, "version"),
    ("push", {"version": "v1", "params": [1, 2]}, "params"),
    ("push", {"params": {}}, "version"),
    ("push", {"version": "v1"}, "params"),
    ("lease", {"action": "steal"}, "action"),
    ("lease", {}, "action"),
    ("lease", {"action": "acquire", "force": "yes"}, "force"),
    ("auth", {"token": ""}, "token"),
    ("auth", {"token": 12345678901234567}, "token"),
    ("auth", {}, "token"),
    ("hello", {"protocol": "1"}, "protocol"),
    ("hello", {"protocol": True}, "protocol"),
    ("hello", {"protocol": 1, "client": "c" * 201}, "client"),
    ("disturb", {"impulse_n_s": [1.0, 2.0]}, "impulse_n_s*"),
    ("disturb", {"impulse_n_s": [1.0, 2.0, "3"]}, "impulse_n_s.2"),
    ("disturb", {}, "impulse_n_s"),
    ("subscribe", {"telemetry": "no"}, "telemetry"),
    ("status", {"extra": 1}, "extra"),
    ("start", {"force": True}, "force"),
])
def test_bad_fields_name_the_field(type_, fields, field):
    e = refused(msg(type_, **fields))
    assert e.code == "invalid", e.message
    assert e.field.startswith(field[:-1]) if field.endswith("*") else e.field == field
    assert e.re == 7 and e.message
    assert e.to_message()["field"] == e.field


def test_bad_id():
    e = refused('{"v": 1, "type": "status", "id": [1]}')
    assert e.code == "invalid" and e.field.startswith("id") and e.re is None
    assert refused(json.dumps({"v": 1, "type": "status", "id": "i" * 65})).field.startswith("id")
    e = refused('{"v": 1, "type": "status", "id": true}')  # not the integer 1
    assert e.code == "invalid" and e.field.startswith("id") and e.re is None


def test_error_message_shape():
    assert error("auth", "wrong token", "token", 3) == {"v": 1, "type": "error", "re": 3, "code": "auth",
                                                          "message": "wrong token", "field": "token"}


def test_dumps_encodes_numpy_and_non_finite_values_as_strict_json():
    text = dumps({"type": "telemetry", "q": np.array([[1.0, np.nan], [np.inf, 2.0]]), "n": np.int64(3),
                  "f": np.float32(0.5), "flag": np.bool_(True), "nested": [{"x": float("nan")}]})
    doc = json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} in the output"))
    assert doc == {"type": "telemetry", "q": [[1.0, None], [None, 2.0]], "n": 3, "f": 0.5, "flag": True,
                   "nested": [{"x": None}]}
    assert " " not in text  # compact


def test_constants():
    assert P.PROTOCOL_VERSION == 1
    assert P.HARD_LIMIT_BYTES > MAX_MESSAGE_BYTES
    assert P.TELEMETRY_HZ >= 20.0
    assert P.HEARTBEAT_PERIOD_S < 0.5 / 2  # several heartbeats per watchdog period
