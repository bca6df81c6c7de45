"""GET / PUT /api/params: the live session's parameter set (the browsers follow a PUT)."""

from __future__ import annotations

from fastapi import APIRouter, Body, Depends

from ...gait.params import GaitParams
from ..context import AppContext
from .deps import get_ctx

router = APIRouter(tags=["params"])


def _state_doc(state) -> dict:
    s = state.result.summary.to_dict() if state.result is not None and state.error is None else None
    return {"version": state.version, "params": state.params.model_dump(mode="json"), "error": state.error,
            "summary": s, "can_undo": state.can_undo, "can_redo": state.can_redo, "label": state.label}


@router.get("/params")
def get_params(ctx: AppContext = Depends(get_ctx)) -> dict:
    """The session's current parameter set, its version and the last analysis verdict."""
    return _state_doc(ctx.session.state())


@router.put("/params")
def put_params(params: GaitParams = Body(...), ctx: AppContext = Depends(get_ctx)) -> dict:
    """Make ``params`` the live set; every open dashboard follows. Returns after the analysis:
    ``error`` says why the set cannot be analysed (the last good drawing is kept)."""
    version = ctx.session.set_params(params, "PUT /api/params")
    return _state_doc(ctx.session.wait_for(version))
