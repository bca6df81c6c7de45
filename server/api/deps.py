"""Dependencies shared by the routers."""

from __future__ import annotations

from fastapi import Request

from ...gait.params import GaitParams
from ..context import AppContext


def get_ctx(request: Request) -> AppContext:
    return request.app.state.ctx


def get_store(ctx: AppContext):
    """The preset store of the context (opened on the data directory if main did not)."""
    if ctx.store is None:
        from ..store import PresetStore

        ctx.store = PresetStore(ctx.data_dir)
    return ctx.store


def start_params(ctx: AppContext) -> GaitParams:
    """The set the session started with (recorded when the routers were installed)."""
    params = ctx.extras.get("start_params")
    if params is None:
        from ...gait.presets import get_preset

        params = get_preset("forward_walk")
    return params
