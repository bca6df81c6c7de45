"""The FastAPI app: wiring only. Routers live in ``server/api/`` (one per resource), domain
errors map to HTTP in one place (``server/api/errors.py``), the viser dashboard is started
and stopped in the lifespan and mounts its page on the app."""

from __future__ import annotations

from contextlib import asynccontextmanager

from fastapi import FastAPI

from .context import AppContext
from .limits import BodyLimits
from .security import install as install_security


def create_app(ctx: AppContext) -> FastAPI:
    from .api import install_routers
    from .api.errors import DEFAULT_RESPONSES

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        if ctx.dashboard is not None:
            ctx.dashboard.start()
        try:
            yield
        finally:
            if ctx.dashboard is not None:
                ctx.dashboard.stop()

    app = FastAPI(title="gaitdeck", version="0.1.0", lifespan=lifespan, responses=DEFAULT_RESPONSES,
                  description="Tune sinusoidal humanoid gaits (J. Han's method, CHARLI-2): analysis, presets, export.")
    app.state.ctx = ctx
    app.add_middleware(BodyLimits)
    install_routers(app, ctx)
    install_security(app, ctx.security)  # outermost: Host, token, Origin and type before the body
    if ctx.dashboard is not None:
        ctx.dashboard.mount(app)
    return app
