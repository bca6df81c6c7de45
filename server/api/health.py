"""GET /api/health."""

from __future__ import annotations

from fastapi import APIRouter, Depends
from pydantic import Field

from ..context import AppContext
from .deps import get_ctx
from .json_models import JsonFloat, ResponseModel

router = APIRouter(tags=["health"])


class Health(ResponseModel):
    status: str = Field(description="'ok'")
    profile: str = Field(description="the robot profile's name")
    version: int = Field(description="the live set's version")
    analysis_ms: JsonFloat = Field(description="how long the last analysis took [ms]")
    dashboard: bool = Field(description="whether the dashboard is served")


@router.get("/health", response_model=Health)
def health(ctx: AppContext = Depends(get_ctx)) -> dict:
    state = ctx.session.state()
    return {"status": "ok", "profile": ctx.profile.name, "version": state.version,
            "analysis_ms": state.analysis_ms, "dashboard": ctx.dashboard is not None}
