"""The bridge's wire protocol: versioned JSON messages over one WebSocket. This module holds
the requests (client -> bridge); :mod:`.replies` holds everything the bridge sends.

Every message is a JSON object ``{"v": 1, "type": ..., "id": ...}``; ``id`` (a string or an
integer of the client's choosing) is echoed in the answer as ``re`` so a client can match
replies. The client speaks first:

======================  ==========================================================  ======
client -> bridge        fields                                                      needs
======================  ==========================================================  ======
hello                   ``protocol`` (int, must be 1), ``client`` (str)             -
auth                    ``token`` (str)                                             hello
lease                   ``action``: acquire | release; ``force`` (bool)             auth
push                    ``version`` (str, 1-64 chars), ``params`` (parameter set)   lease
start / stop / reset    -                                                           lease
estop                   -                                                           auth
disturb                 ``impulse_n_s`` [x, y, z] (physics only)                    lease
heartbeat               -                                                           auth
status                  -                                                           auth
subscribe               ``telemetry`` (bool)                                        auth
======================  ==========================================================  ======

Answers: ``{"type": "ok", "re": id, ...}`` or ``{"type": "error", "re": id, "code": ...,
"message": ..., "field": ...}`` (codes: :data:`ERROR_CODES`). Pushed sets are answered
``accepted`` or ``refused`` (with the reasons, the analysis summary and, from bridge 0.5, the
refusal's ``code``: :data:`REFUSAL_CODES`). From bridge 0.5 start, stop and reset are answered
with what the engine did on its next tick: ``ok`` with ``state`` (after it) and ``detail``, or
the error ``refused`` with ``reasons`` and ``state`` (a start with nothing pushed, during an
e-stop, fault or fall, or while stopping); an older bridge answers ``ok`` at once and sends the
refusal only as a ``refused`` event. The bridge also sends, unasked: ``event`` (applying,
applied, staged, standing, watchdog, estop, fault, fallen, ...), ``status`` (on every state
change) and ``telemetry`` (batches of samples, 25 per second, to subscribers).

Anyone authenticated may e-stop (safety first); everything that moves the robot needs the
operator lease, which one client holds at a time (``force`` takes it from another operator,
who is told). A message that is not JSON, too big (> ``MAX_MESSAGE_BYTES``), of an unknown
type, or with a bad field gets an ``error`` naming the field and changes nothing. A bug on the
bridge while handling a message is answered ``internal`` (and logged there); the link stays.
"""

from __future__ import annotations

import json
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from ..gait.jsonable import to_jsonable
from ..kinematics.documents import DocumentError, Limits, parse_json, quote
from ..kinematics.errors import GaitdeckError

PROTOCOL_VERSION = 1
MAX_MESSAGE_BYTES = 256 * 1024
#: The websocket layer refuses frames beyond this outright (closes with 1009).
HARD_LIMIT_BYTES = 4 * MAX_MESSAGE_BYTES
#: a message is a few kB at most (a push); no NaN literals, no key twice
MESSAGE_LIMITS = Limits(max_bytes=MAX_MESSAGE_BYTES, max_depth=12, max_nodes=20_000, max_int_digits=30,
                        allow_nan=False)
TELEMETRY_HZ = 25.0
HEARTBEAT_PERIOD_S = 0.1  # clients send one every 100 ms; the watchdog trips after 0.5 s
#: answered at once even while the same client's push is validated (15-100 ms, a second or more
#: on a small robot computer or a loaded machine): the operator's heartbeats must reach the
#: watchdog and an e-stop must not wait for an analysis. They overtake only that push: any other
#: message waits for it, and what comes after that message waits behind it (an estop never
#: overtakes a reset).
OVERTAKE = frozenset({"estop", "heartbeat", "status", "subscribe"})

MessageId = Union[Annotated[str, Field(max_length=64)], int, None]


class _Msg(BaseModel):
    # strict: "yes" is not a bool, "1" not an int (as in the parameter schema); ints pass as floats
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)
    v: Literal[1] = Field(description="protocol version")
    id: MessageId = None


class Hello(_Msg):
    type: Literal["hello"]
    protocol: int
    client: str = Field(default="", max_length=200)


class Auth(_Msg):
    type: Literal["auth"]
    token: str = Field(min_length=1, max_length=200)


class Lease(_Msg):
    type: Literal["lease"]
    action: Literal["acquire", "release"]
    force: bool = False


class Push(_Msg):
    type: Literal["push"]
    version: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.:+-]+$")
    params: dict[str, Any]


class Simple(_Msg):
    type: Literal["start", "stop", "reset", "estop", "heartbeat", "status"]


class Disturb(_Msg):
    type: Literal["disturb"]
    impulse_n_s: list[float] = Field(min_length=3, max_length=3, description="impulse on the torso, world frame [N s]")


class Subscribe(_Msg):
    type: Literal["subscribe"]
    telemetry: bool = True


Message = Annotated[Union[Hello, Auth, Lease, Push, Simple, Disturb, Subscribe], Field(discriminator="type")]
_ADAPTER = TypeAdapter(Message)
MESSAGE_TYPES = ("hello", "auth", "lease", "push", "start", "stop", "reset", "estop", "heartbeat", "status",
                 "disturb", "subscribe")


#: every ``code`` of an ``error`` answer, and what it means
ERROR_CODES = {
    "malformed": "not a JSON object (or not UTF-8)",
    "too_big": f"larger than {MAX_MESSAGE_BYTES} bytes",
    "version": "a protocol version this bridge does not speak",
    "unknown_type": "a message type this bridge does not know",
    "invalid": "a field is missing or wrong (``field`` names it)",
    "hello_first": "hello must come first",
    "auth": "wrong token (3 in a row close the connection)",
    "auth_required": "authenticate first",
    "lease_held": "another client holds the operator lease (take it with force)",
    "lease_required": "the command needs the operator lease, which this client does not hold",
    "not_supported": "the backend cannot do it (disturb on a real robot)",
    "rate_limited": "more requests a second than a client other than the operator may send (e-stops never are)",
    "refused": "the engine did not carry out start / stop / reset in the robot's state (``reasons``, ``state``)",
    "engine_timeout": "the engine did not take the command within 2 s (its loop is not running); not carried out",
    "internal": "a bug on the bridge (logged there); the link stays",
}
#: the ``code`` of a ``refused`` push verdict (bridge 0.5 on; an older bridge sends none)
REFUSAL_CODES = {
    "invalid": "the set fails its checks (schema, ZMP margin, joint limits, the transition)",
    "robot_state": "the engine does not stage it now: e-stop, fault or fall (reset first), or the robot's "
                   "motion changed while the set was checked (push it again)",
    "lease": "the operator lease went to another client while the set was checked",
    "engine_timeout": "the engine did not take the set within 2 s; it was not staged",
}


class ProtocolError(GaitdeckError):
    """A message the bridge cannot take: code (:data:`ERROR_CODES`), message and the field at
    fault; ``extra`` fields go into the error answer as they are (``reasons``, ``state``)."""

    def __init__(self, code: str, message: str, field: str | None = None, re: Any = None, **extra):
        super().__init__(message)
        self.code, self.message, self.field, self.re, self.extra = code, message, field, re, extra

    def to_message(self) -> dict:
        return {**error(self.code, self.message, self.field, self.re), **self.extra}


def error(code: str, message: str, field: str | None = None, re: Any = None) -> dict:
    """An ``error`` answer (:class:`.replies.ErrorReply`)."""
    from .replies import ErrorReply, wire  # replies builds on this module

    return wire(ErrorReply(re=re, code=code, message=message, field=field))


def _not_json(constant: str):
    """Python's json reads NaN and Infinity; JSON has neither (a NaN impulse would reach physics)."""
    raise ValueError(f"{constant} is not a JSON value")


def _id_of(raw: str | bytes):
    """The id of a message too big to take, so the error reaches the caller waiting on it (a
    client matches answers by id). Best effort; the websocket layer bounds the size at
    ``HARD_LIMIT_BYTES``, so this costs a few ms at most."""
    if len(raw) > HARD_LIMIT_BYTES:
        return None
    try:
        doc = json.loads(raw, parse_constant=_not_json)
    except (ValueError, RecursionError):
        return None
    return _reply_id(doc) if isinstance(doc, dict) else None


def _reply_id(doc: dict):
    mid = doc.get("id")
    return mid if isinstance(mid, (str, int)) and not isinstance(mid, bool) else None


def parse(raw: str | bytes):
    """One client message -> a model; :class:`ProtocolError` names what is wrong."""
    if isinstance(raw, bytes):
        size = len(raw)
        if size > MAX_MESSAGE_BYTES:
            raise ProtocolError("too_big", f"message of {size} bytes exceeds {MAX_MESSAGE_BYTES}", None, _id_of(raw))
        try:
            raw = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise ProtocolError("malformed", "binary frames must be UTF-8 JSON") from None
    else:  # the limit is in bytes: a text frame's size on the wire is its UTF-8 length
        size = len(raw) if raw.isascii() else len(raw.encode("utf-8", "surrogatepass"))
    if size > MAX_MESSAGE_BYTES:
        raise ProtocolError("too_big", f"message of {size} bytes exceeds {MAX_MESSAGE_BYTES}", None, _id_of(raw))
    try:
        doc = parse_json(raw, MESSAGE_LIMITS, what="message")
    except DocumentError as e:  # not JSON, a key twice ({"type": "status", "type": "estop"}), too deep
        raise ProtocolError("malformed", e.reason, e.field or None) from None
    if not isinstance(doc, dict):
        raise ProtocolError("malformed", "a message must be a JSON object")
    re = _reply_id(doc)
    if doc.get("v") != PROTOCOL_VERSION or isinstance(doc.get("v"), bool):
        raise ProtocolError("version", f"protocol version {quote(doc.get('v'))} is not supported; this bridge speaks "
                                       f"{PROTOCOL_VERSION}", "v", re)
    if doc.get("type") not in MESSAGE_TYPES:
        raise ProtocolError("unknown_type", f"unknown message type {quote(doc.get('type'))}; known: "
                                            f"{', '.join(MESSAGE_TYPES)}", "type", re)
    try:
        return _ADAPTER.validate_python(doc)
    except ValidationError as e:
        first = e.errors()[0]
        loc = [str(x) for x in first["loc"][1:]]  # drop the union tag
        raise ProtocolError("invalid", first["msg"], ".".join(loc) or None, re) from None


def dumps(msg: dict) -> str:
    """Encode a bridge message (numpy values as lists; NaN / inf as null: JSON has neither)."""
    return json.dumps(to_jsonable(msg), separators=(",", ":"), allow_nan=False)
