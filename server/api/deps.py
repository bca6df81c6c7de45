"""Dependencies shared by the routers."""

from __future__ import annotations

from fastapi import Request

from ..context import AppContext
from ..files import store_of as get_store  # noqa: F401  (the routers' name for it)


def get_ctx(request: Request) -> AppContext:
    return request.app.state.ctx
