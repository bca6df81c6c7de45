"""Domain errors -> HTTP, in one place: a bad field or an unreachable pose is 422 with the
field path and the reason; an unknown preset 404; a read-only or unreadable preset 409, and
a change against a version of the live set that is no longer current 409; an
analysis that does not finish in time 503. Nothing the client sends may produce a 5xx.

Every error body has the same shape: ``{"detail": "...", "errors": [{"field", "reason"}]}``
(plus ``unreachable`` for an unreachable pose)."""

from __future__ import annotations

import re
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException

from ...gait.jsonable import to_jsonable
from ...kinematics.documents import DocumentTooLargeError
from ...kinematics.errors import InputError, UnreachablePoseError
from ..robot_link import RobotLinkError
from ..files import field_errors
from ..session import VersionConflictError
from ..store import PresetNotFoundError, PresetUnreadableError, ReadOnlyPresetError, StoreError

_FIELD_PREFIX = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z0-9_]+)*): (.*)$", re.S)


class PayloadTooLargeError(InputError):
    """A request body larger than the endpoint takes (413)."""


class FieldError(BaseModel):
    field: str = Field(description="dotted path of the offending field ('' for the whole body)")
    reason: str


class ErrorBody(BaseModel):
    """The body of every 4xx / 5xx answer; the optional fields come with the errors named."""

    detail: str
    errors: list[FieldError] = Field(default_factory=list)
    unreachable: dict[str, Any] | None = Field(default=None, description="an unreachable pose: leg, time_s, "
                                                                         "deficit_m, message (422)")
    current_version: int | None = Field(default=None, description="a version conflict: the live set's version (409)")
    set_version: int | None = Field(default=None, description="a version conflict: the version of the live "
                                                              "set's last change (409)")
    file: str | None = Field(default=None, description="an unreadable preset: its file (409)")
    kind: str | None = Field(default=None, description="physics_off (409), or a robot error: not_connected, lease, "
                                                       "recording, state, refused, bad_url, auth, not_recorded or link")
    verdict: dict[str, Any] | None = Field(default=None, description="a refused or unknown push: the bridge's verdict")


def error_responses(*codes: int) -> dict:
    """OpenAPI ``responses`` entries for the given error codes (all share :class:`ErrorBody`)."""
    what = {404: "unknown preset", 409: "read-only (built-in) or unreadable preset, or a change based on a version "
                                        "of the live set that is no longer current", 413: "body too large",
            415: "unsupported media type", 422: "invalid field (path and reason) or unreachable pose",
            503: "the analysis did not finish in time, or the link to the robot bridge failed"}
    return {c: {"model": ErrorBody, "description": what.get(c, "error")} for c in codes}


#: every operation's other refusals, in the one body shape: the door's 401 / 403 / 415
#: (``server.security``), 413 (``server.limits``), and FastAPI's own 4xx
DEFAULT_RESPONSES = {"4XX": {"model": ErrorBody, "description": "refused (any other 4xx, same body)"}}


def _fold(loc: str, msg: str) -> tuple[str, str]:
    """Validators report the sub-path in the message ("terms.0.amplitude: ..."): fold it into the field."""
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    m = _FIELD_PREFIX.match(msg)
    if m and (not loc or m.group(1).startswith("terms.")):
        loc = f"{loc}.{m.group(1)}" if loc else m.group(1)
        msg = m.group(2)
    return loc, msg


def _field_errors(exc: RequestValidationError) -> list[dict]:
    out = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err.get("loc", ()) if p not in ("body", "query", "path", "header"))
        loc, msg = _fold(loc, str(err.get("msg", "invalid")))
        if err.get("type") == "finite_number":
            msg = "must be a finite number (NaN and infinity are refused)"
        elif err.get("type") == "json_invalid":
            ctx = err.get("ctx") or {}
            msg = f"not valid JSON: {ctx.get('error', msg)}"
        out.append({"field": loc, "reason": msg})
    return out or [{"field": "", "reason": "invalid request"}]


def _error(status: int, detail: str, field: str, reason: str, **extra) -> JSONResponse:
    return JSONResponse(status_code=status, content=to_jsonable({"detail": detail, "errors": [
        {"field": field, "reason": reason}], **extra}))


def _refused(status: int, exc: Exception, **extra) -> JSONResponse:
    return JSONResponse(status_code=status, content=to_jsonable({"detail": str(exc), "errors": field_errors(exc),
                                                                 **extra}))


def install(app: FastAPI) -> None:
    @app.exception_handler(InputError)
    async def input_error(request: Request, exc: InputError):
        return _refused(422, exc)

    @app.exception_handler(PayloadTooLargeError)
    @app.exception_handler(DocumentTooLargeError)
    async def too_large(request: Request, exc: InputError):
        return _error(413, str(exc), exc.field, exc.reason)

    @app.exception_handler(UnreachablePoseError)
    async def unreachable(request: Request, exc: UnreachablePoseError):
        return _error(422, str(exc), "pose", str(exc), unreachable=exc.to_dict())

    @app.exception_handler(RequestValidationError)
    async def request_validation(request: Request, exc: RequestValidationError):
        errors = _field_errors(exc)
        return JSONResponse(status_code=422, content=to_jsonable(
            {"detail": "; ".join(f"{e['field']}: {e['reason']}" if e["field"] else e["reason"] for e in errors),
             "errors": errors}))

    @app.exception_handler(PresetNotFoundError)
    async def not_found(request: Request, exc: PresetNotFoundError):
        return _refused(404, exc)

    @app.exception_handler(ReadOnlyPresetError)
    async def read_only(request: Request, exc: ReadOnlyPresetError):
        return _refused(409, exc)

    @app.exception_handler(PresetUnreadableError)
    async def unreadable(request: Request, exc: PresetUnreadableError):
        return _refused(409, exc, file=str(exc.path))

    @app.exception_handler(VersionConflictError)
    async def version_conflict(request: Request, exc: VersionConflictError):
        return _refused(409, exc, current_version=exc.current, set_version=exc.set_version)

    @app.exception_handler(StoreError)
    async def store_error(request: Request, exc: StoreError):
        return _refused(409, exc)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException):
        # FastAPI's own 4xx (unknown route, wrong method, a body it cannot parse) in the same shape
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        return JSONResponse(status_code=exc.status_code, headers=getattr(exc, "headers", None),
                            content={"detail": detail, "errors": [{"field": "", "reason": detail}]})

    @app.exception_handler(RobotLinkError)
    async def robot_error(request: Request, exc: RobotLinkError):
        status = {"not_connected": 409, "lease": 409, "recording": 409, "refused": 422, "bad_url": 422,
                  "auth": 422, "not_recorded": 404, "link": 503}.get(exc.kind, 409)
        reasons = exc.reasons or [exc.message]
        body = {"detail": exc.message, "kind": exc.kind,
                "errors": [{"field": exc.field, "reason": r} for r in reasons]}
        if exc.detail is not None:
            body["verdict"] = exc.detail
        return JSONResponse(status_code=status, content=to_jsonable(body))

    @app.exception_handler(TimeoutError)
    async def timeout(request: Request, exc: TimeoutError):
        return _error(503, f"the analysis did not finish in time: {exc}", "", str(exc))
