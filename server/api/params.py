"""The live session's parameter set: GET / PUT /api/params, undo, redo, reset.

Every change goes through the shared session (the browsers follow it) and the answer comes
after its analysis: ``error`` says why the set cannot be analysed (the last good drawing is
kept), ``summary`` is the verdict of the set when it can.

PUT takes back what GET gives: the envelope ``{version, params, ...}`` (its ``version`` is an
optimistic-concurrency check: 409 when the live set changed after that version), a bare set
(no check) or a parameter file as ``GET /api/export`` writes it.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Body, Depends
from pydantic import BaseModel, ConfigDict, Field

from ...gait.jsonable import to_jsonable
from ...gait.errors import ParamsError
from ...gait.params import GaitParams
from ..context import AppContext
from ..files import apply_set
from ..session import UNNAMED
from ..store import NAME_PATTERN
from .bodies import GAIT_PARAMS_REF, PARAMS_FILE_SCHEMA, YAML_FILE_SCHEMA, read_set_body, schema_ref
from .deps import get_ctx, get_store
from .errors import error_responses
from .json_models import AnalysisError, ResponseModel, SummaryModel

router = APIRouter(tags=["params"])


class ResetRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    preset: str | None = Field(default=None, pattern=NAME_PATTERN,
                               description="a built-in or saved preset; omitted: the set the session started with")


class LiveSetEnvelope(BaseModel):
    """What GET /api/params returns, as a PUT body: ``params`` is the set; ``version``, when
    given, must still be current for the set (409 otherwise); ``name`` renames the set; the
    other fields are GET's read-only ones, accepted and ignored."""

    model_config = ConfigDict(extra="forbid")

    params: GaitParams
    version: int | None = Field(default=None, ge=1, strict=True, description="the version this change is based on (from GET); "
                                                                 "409 if the live set changed after it")
    name: str | None = Field(default=None, pattern=NAME_PATTERN, description="the set's name (used in export file names)")
    error: dict | None = Field(default=None, description="read-only (ignored)")
    summary: dict | None = Field(default=None, description="read-only (ignored)")
    can_undo: bool | None = Field(default=None, description="read-only (ignored)")
    can_redo: bool | None = Field(default=None, description="read-only (ignored)")
    label: str | None = Field(default=None, description="read-only (ignored)")


class LiveSet(ResponseModel):
    """The session's live set and its analysis (the answer of every params endpoint)."""

    version: int = Field(description="PUT it back to change the set only if nobody else did meanwhile")
    params: GaitParams
    name: str = Field(description="the preset, file or saved set it came from (export file names carry it)")
    error: AnalysisError | None = Field(description="why the set cannot be analysed (the last good drawing is kept)")
    summary: SummaryModel | None = Field(description="the verdict of the set, when it can be analysed")
    can_undo: bool
    can_redo: bool
    label: str = Field(description="what made the last change")


PUT_BODY = {
    "requestBody": {
        "required": True,
        "description": "what GET /api/params returned (optionally changed; its version is checked), "
                       "a bare parameter set (no check), or a parameter file as GET /api/export?format=json|yaml "
                       "writes it",
        "content": {"application/json": {"schema": {"anyOf": [schema_ref(LiveSetEnvelope), GAIT_PARAMS_REF, PARAMS_FILE_SCHEMA]}},
                    "application/yaml": {"schema": YAML_FILE_SCHEMA}},
    }
}


def state_doc(state) -> dict:
    """The JSON answer of every params endpoint (and of an import that applies its set)."""
    s = state.result.summary.to_dict() if state.result is not None and state.error is None else None
    return to_jsonable({"version": state.version, "params": state.params.model_dump(mode="json"), "name": state.name,
                        "error": state.error, "summary": s, "can_undo": state.can_undo, "can_redo": state.can_redo,
                        "label": state.label})


def apply_params(ctx: AppContext, params, label: str, name: str | None = None, if_version: int | None = None) -> dict:
    return state_doc(apply_set(ctx, params, label, name=name, if_version=if_version))


@router.get("/params", response_model=LiveSet)
def get_params(ctx: AppContext = Depends(get_ctx)) -> dict:
    """The session's current set: ``version`` (PUT it back to change the set only if nobody
    else did meanwhile), ``params``, ``name`` (the preset, file or saved set it came from;
    export file names carry it), ``error`` / ``summary`` of its analysis, ``can_undo`` /
    ``can_redo`` and ``label`` (what made the last change)."""
    return state_doc(ctx.session.state())


@router.put("/params", response_model=LiveSet, openapi_extra=PUT_BODY, responses=error_responses(409, 422, 503))
def put_params(body: Any = Body(default=None), ctx: AppContext = Depends(get_ctx)) -> dict:
    """Make a set the live set; every open dashboard follows. The body is what GET returned
    (``version`` checked: 409 when the live set changed after it), a bare set, or a parameter
    file. Returns after the analysis: ``error`` says why the set cannot be analysed (the
    last good drawing is kept)."""
    got = read_set_body(body, LiveSetEnvelope)
    if got.params is None:
        raise ParamsError("params", "the body carries no parameter set (send GET /api/params' body, a set or a file)")
    if got.file is not None:
        name = got.file.name if got.file.envelope else UNNAMED  # a bare set: where it came from is not known
        return apply_params(ctx, got.params, "PUT /api/params", name=name)
    env = got.wrapper
    return apply_params(ctx, env.params, "PUT /api/params", name=env.name, if_version=env.version)


@router.post("/params/undo", response_model=LiveSet, responses=error_responses(503))
def undo(ctx: AppContext = Depends(get_ctx)) -> dict:
    """Step back in the session's history (a no-op at its start: ``can_undo`` is false)."""
    return state_doc(ctx.session.wait_for(ctx.session.undo()))


@router.post("/params/redo", response_model=LiveSet, responses=error_responses(503))
def redo(ctx: AppContext = Depends(get_ctx)) -> dict:
    """Step forward again after an undo (a no-op when there is nothing to redo)."""
    return state_doc(ctx.session.wait_for(ctx.session.redo()))


@router.post("/params/reset", response_model=LiveSet, responses=error_responses(404, 409, 422, 503))
def reset(req: ResetRequest | None = Body(default=None), ctx: AppContext = Depends(get_ctx)) -> dict:
    """Make a preset (built-in or saved) the live set, or with no body the set the session
    started with. Undoable like any change."""
    if req is None or req.preset is None:
        return apply_params(ctx, ctx.start_params, "reset to the start set", name=ctx.start_name)
    return apply_params(ctx, get_store(ctx).params(req.preset), f"reset to {req.preset}", name=req.preset)
