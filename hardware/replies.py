"""The bridge's side of the wire protocol: every message it sends, as a model.

The requests are in :mod:`.protocol`; these are the answers (``hello``, ``ok``, ``error``,
``accepted`` / ``refused``) and the messages sent unasked (``status``, ``event``,
``telemetry``). The bridge builds each with :func:`wire`, and a client reads each with
:func:`read` before it trusts a field: a remote bridge is another program, of another version,
possibly broken. Fields a newer bridge adds pass through (``extra="allow"``); a known field of
the wrong type is refused, naming it. A telemetry sample is checked on its own
(:func:`sample_problem`), so one bad sample costs that sample, not its batch.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Annotated, Any, Literal, Optional, Union

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, create_model

from ..kinematics.documents import quote
from ..kinematics.errors import GaitdeckError
from .protocol import PROTOCOL_VERSION, MessageId
from .telemetry_sample import TelemetrySample

#: a finite number; ints pass (strict: a bool or a numeric string does not)
Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Count = Annotated[int, Field(strict=True, ge=0)]


class _Part(BaseModel):
    model_config = ConfigDict(extra="allow", frozen=True, strict=True)


class _Out(_Part):
    v: Literal[1] = PROTOCOL_VERSION
    re: MessageId = None


class RampState(_Part):
    """The ramp under way (``ramp_plan.Ramp.describe``)."""

    kind: str
    version: Optional[str] = None
    progress: Number = Field(ge=0.0, le=1.0)


class SafetyLimits(_Part):
    """What a push must meet on this bridge: its margin and its engine's ramp lengths [cycles]."""

    min_zmp_margin_m: Number
    ramp_cycles: Number
    stand_ramp_cycles: Number
    entry_cycles: Number
    gate: Optional[str] = None  # the push gate's policy (push_gate.POLICIES); a bridge before 0.6 lacks it
    gate_rule: Optional[str] = None  # the policy in a sentence


class BridgeStatus(_Part):
    """``status`` (its own message, and in the auth answer). Fields a bridge before 0.5 lacks
    are optional."""

    state: str
    reason: str = ""
    phase: Optional[Number] = Field(default=None, description="where in the gait cycle [0, 1)")
    cycles: Optional[Number] = Field(default=None, description="cycles walked since the start")
    time_s: Optional[Number] = None
    applied_version: Optional[str] = None
    staged_version: Optional[str] = None
    walking_version: Optional[str] = None
    ramp: Optional[RampState] = None
    stop_request: Optional[str] = None
    faults: list[dict[str, Any]] = []
    rate_hz: Optional[Number] = None
    missed_ticks: Optional[Count] = None
    rate_limited_ticks: Optional[Count] = None
    backend: dict[str, Any] = {}
    operator: Optional[str] = None
    clients: Optional[Count] = None
    connections: Optional[Count] = None
    boot_id: Optional[str] = None
    bridge: Optional[str] = None
    profile: Optional[str] = None
    safety: Optional[SafetyLimits] = None


class LoopStats(_Part):
    """The engine loop's lateness over its last ticks [ms] (``tick_loop.TickLoop.stats``)."""

    ticks: Count
    late_p50_ms: Optional[Number] = None
    late_p99_ms: Optional[Number] = None
    late_max_ms: Optional[Number] = None
    missed_ticks: Optional[Count] = None
    sim_lag_s: Optional[Number] = None


class HelloReply(_Out):
    type: Literal["hello"] = "hello"
    protocol: int = Field(strict=True)
    bridge: str
    backend: dict[str, Any] = {}
    profile: str
    rate_hz: Number
    auth_required: bool = True


class Ok(_Out):
    """The answer to auth, lease, heartbeat, subscribe, estop, start, stop, reset, disturb;
    each sets the fields that say what it did."""

    type: Literal["ok"] = "ok"
    authenticated: Optional[bool] = None
    status: Optional[BridgeStatus] = None  # auth: the bridge as it stands
    operator: Optional[bool] = None  # lease, heartbeat: whether this client holds the lease
    telemetry: Optional[bool] = None  # subscribe
    state: Optional[str] = None  # estop, start, stop, reset: the engine's state after it
    detail: Optional[str] = None  # start, stop, reset: what the engine did


class ErrorReply(_Out):
    """A request not carried out: ``code`` (``protocol.ERROR_CODES``), the field at fault."""

    type: Literal["error"] = "error"
    code: str
    message: str = ""
    field: Optional[str] = None
    reasons: Optional[list[str]] = None  # refused: the engine's reasons
    state: Optional[str] = None  # refused: the engine's state


class PushVerdict(_Out):
    """The answer to a push: ``accepted`` (staged; ``applies`` says when) or ``refused``."""

    type: Literal["accepted", "refused"]
    accepted: bool
    version: str
    reasons: list[str] = []
    errors: list[dict[str, Any]] = []  # field-located input errors
    summary: Optional[dict[str, Any]] = None  # the analysis summary (gait.checks.Summary)
    changes: list[dict[str, Any]] = []  # field, from, to
    applies: Optional[str] = None  # accepted: "on start", "at the next cycle boundary", ...
    code: Optional[str] = None  # refused: ``protocol.REFUSAL_CODES``
    warnings: list[str] = []  # accepted, but said: what the gate excused and why
    gate: Optional[dict[str, Any]] = None  # {"policy", "physics": the physics verdict or None}


class StatusMessage(_Out):
    type: Literal["status"] = "status"
    status: BridgeStatus


class EventMessage(_Out):
    """What the engine did (applying, applied, staged, standing, watchdog, estop, fault,
    fallen, refused, interrupted, abandoned, lease_lost, ...); the fields vary by event."""

    type: Literal["event"] = "event"
    event: str
    time_s: Optional[Number] = None
    tick: Optional[Count] = None
    state: Optional[str] = None
    version: Optional[str] = None
    reason: Optional[str] = None
    reasons: Optional[list[str]] = None
    cause: Optional[str] = None  # standing: opened, stop, watchdog, reset
    command: Optional[str] = None  # refused: the command refused
    faults: Optional[list[dict[str, Any]]] = None
    applies: Optional[str] = None  # staged: when it applies
    at_phase: Optional[Number] = None  # applying: the boundary it starts at [cycles]
    ramp_cycles: Optional[Number] = None  # applying: the ramp's length [cycles]
    phase: Optional[Number] = None  # applied: where it ended [cycles]
    by: Optional[str] = None  # lease_lost: who took the lease


class TelemetryMessage(_Out):
    """A batch of samples (each checked by :func:`sample_problem`) and the loop's timing."""

    type: Literal["telemetry"] = "telemetry"
    samples: list[Any]
    loop: Optional[LoopStats] = None


Reply = Annotated[Union[HelloReply, Ok, ErrorReply, PushVerdict, StatusMessage, EventMessage, TelemetryMessage],
                  Field(discriminator="type")]
_REPLY = TypeAdapter(Reply)
REPLY_TYPES = ("hello", "ok", "error", "accepted", "refused", "status", "event", "telemetry")


class ReplyError(GaitdeckError):
    """A message from the bridge off its model: ``field`` and ``reason``."""

    def __init__(self, field: str, reason: str):
        super().__init__(f"{field or 'message'}: {reason}")
        self.field, self.reason = field, reason


def _first_problem(e: ValidationError, skip: int = 0) -> ReplyError:
    err = e.errors()[0]
    loc = ".".join(str(x) for x in err["loc"][skip:])
    got = "" if err["type"] == "missing" else f" (got {quote(err.get('input'), 40)})"
    return ReplyError(loc, err["msg"] + got)


def wire(message: _Out) -> dict:
    """A message as the bridge sends it: what was set, ``v`` and ``type`` first. A message made
    with ``model_construct`` from the engine's own values (numpy numbers among them: the wire
    encoder takes them) is dumped as it is."""
    body = message.model_dump(exclude_unset=True, exclude={"v", "type"}, warnings=False)
    return {"v": message.v, "type": message.type, **body}


def read(doc: dict) -> dict:
    """Check a message from the bridge against its model; the message is returned as it came
    (the rest of the client reads dicts). A type this client does not know passes (a newer
    bridge's); :class:`ReplyError` names a known type's bad field."""
    if doc.get("type") not in REPLY_TYPES:
        return doc
    try:
        _REPLY.validate_python(doc)
    except ValidationError as e:
        raise _first_problem(e, skip=1) from None  # the first loc is the union's tag
    return doc


def _array_type(shape: tuple[int, ...]):
    inner: Any = Optional[Number]
    for n in reversed(shape):
        inner = Annotated[list[inner], Field(min_length=n, max_length=n)]
    return Optional[inner]


_JSON_TYPES: dict[Any, Any] = {"number": Number, "integer": Annotated[int, Field(strict=True)], "string": str,
                               "boolean": bool}


@lru_cache(maxsize=1)
def _sample_model() -> type[BaseModel]:
    """The telemetry sample's model, from :class:`TelemetrySample`'s fields: ``t`` required,
    the rest optional (a bridge before 0.5 sends fewer), arrays of their shape (nulls inside:
    not read this tick)."""
    from dataclasses import fields

    spec: dict[str, Any] = {}
    for f in fields(TelemetrySample):
        meta = f.metadata
        if meta["shape"] is not None:
            kind = _array_type(meta["shape"])
        elif isinstance(meta["json_type"], list):  # [T, "null"]
            kind = Optional[_JSON_TYPES.get(meta["json_type"][0], dict[str, Any])]
        else:
            kind = Optional[_JSON_TYPES.get(meta["json_type"], dict[str, Any])]
        spec[f.name] = (Number, ...) if f.name == "t" else (kind, None)
    return create_model("TelemetrySampleIn", __config__=ConfigDict(extra="allow", strict=True), **spec)


def sample_problem(sample) -> str | None:
    """Why a telemetry sample from a bridge cannot be used ("FIELD: reason"), or None."""
    if not isinstance(sample, dict):
        return f"a sample is a {type(sample).__name__}, not an object"
    try:
        _sample_model().model_validate(sample)
    except ValidationError as e:
        return str(_first_problem(e))
    return None


__all__ = ["HelloReply", "Ok", "ErrorReply", "PushVerdict", "StatusMessage", "EventMessage", "TelemetryMessage",
           "BridgeStatus", "LoopStats", "RampState", "SafetyLimits", "Reply", "REPLY_TYPES", "ReplyError", "wire",
           "read", "sample_problem"]
