"""GET /api/health."""

from __future__ import annotations

from fastapi import APIRouter, Depends

from ..context import AppContext
from .deps import get_ctx

router = APIRouter(tags=["health"])


@router.get("/health")
def health(ctx: AppContext = Depends(get_ctx)) -> dict:
    state = ctx.session.state()
    return {"status": "ok", "profile": ctx.profile.name, "version": state.version,
            "analysis_ms": state.analysis_ms, "dashboard": ctx.dashboard is not None}
