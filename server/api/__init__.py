"""HTTP routers under ``/api``, one module per resource."""

from __future__ import annotations

from fastapi import FastAPI

from ..context import AppContext
from . import errors, health, params


def install_routers(app: FastAPI, ctx: AppContext) -> None:
    errors.install(app)
    for module in (health, params):
        app.include_router(module.router, prefix="/api")
