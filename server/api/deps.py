"""Dependencies shared by the routers."""

from __future__ import annotations

from fastapi import Request

from ...gait.params import GaitParams
from ..context import AppContext
from ..files import store_of as get_store  # noqa: F401  (the routers' name for it)


def get_ctx(request: Request) -> AppContext:
    return request.app.state.ctx


def start_params(ctx: AppContext) -> GaitParams:
    """The set the session started with (recorded when the routers were installed)."""
    params = ctx.extras.get("start_params")
    if params is None:
        from ...gait.presets import get_preset

        params = get_preset("forward_walk")
    return params
