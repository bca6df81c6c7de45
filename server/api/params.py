"""The live session's parameter set: GET / PUT /api/params, undo, redo, reset.

Every change goes through the shared session (the browsers follow it) and the answer comes
after its analysis: ``error`` says why the set cannot be analysed (the last good drawing is
kept), ``summary`` is the verdict of the set when it can.
"""

from __future__ import annotations

from fastapi import APIRouter, Body, Depends
from pydantic import BaseModel, ConfigDict, Field

from ...gait.analysis import to_jsonable
from ...gait.params import GaitParams
from ..context import AppContext
from ..store import NAME_PATTERN
from .deps import get_ctx, get_store, start_params
from .errors import error_responses

router = APIRouter(tags=["params"])


class ResetRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    preset: str | None = Field(default=None, pattern=NAME_PATTERN,
                               description="a built-in or saved preset; omitted: the set the session started with")


def state_doc(state) -> dict:
    """The JSON answer of every params endpoint (and of an import that applies its set)."""
    s = state.result.summary.to_dict() if state.result is not None and state.error is None else None
    return to_jsonable({"version": state.version, "params": state.params.model_dump(mode="json"), "error": state.error,
                        "summary": s, "can_undo": state.can_undo, "can_redo": state.can_redo, "label": state.label})


def apply_params(ctx: AppContext, params, label: str) -> dict:
    version = ctx.session.set_params(params, label)
    return state_doc(ctx.session.wait_for(version))


@router.get("/params")
def get_params(ctx: AppContext = Depends(get_ctx)) -> dict:
    """The session's current parameter set, its version and the last analysis verdict."""
    return state_doc(ctx.session.state())


@router.put("/params", responses=error_responses(422, 503))
def put_params(params: GaitParams = Body(...), ctx: AppContext = Depends(get_ctx)) -> dict:
    """Make ``params`` the live set; every open dashboard follows. Returns after the analysis:
    ``error`` says why the set cannot be analysed (the last good drawing is kept)."""
    return apply_params(ctx, params, "PUT /api/params")


@router.post("/params/undo", responses=error_responses(503))
def undo(ctx: AppContext = Depends(get_ctx)) -> dict:
    """Step back in the session's history (a no-op at its start: ``can_undo`` is false)."""
    return state_doc(ctx.session.wait_for(ctx.session.undo()))


@router.post("/params/redo", responses=error_responses(503))
def redo(ctx: AppContext = Depends(get_ctx)) -> dict:
    """Step forward again after an undo (a no-op when there is nothing to redo)."""
    return state_doc(ctx.session.wait_for(ctx.session.redo()))


@router.post("/params/reset", responses=error_responses(404, 409, 422, 503))
def reset(req: ResetRequest | None = Body(default=None), ctx: AppContext = Depends(get_ctx)) -> dict:
    """Make a preset (built-in or saved) the live set, or with no body the set the session
    started with. Undoable like any change."""
    if req is None or req.preset is None:
        return apply_params(ctx, start_params(ctx), "reset to the start set")
    return apply_params(ctx, get_store(ctx).params(req.preset), f"reset to {req.preset}")
