"""HTTP routers under ``/api``, one module per resource.

health (GET /api/health), robot (GET /api/profile, GET /api/urdf), bounds (GET / POST /api/bounds: the
robot-aware ranges of the stance fields), params (GET / PUT
/api/params, undo, redo, reset), analysis (POST /api/analyze, POST /api/ik), physics (POST /api/simulate, GET /api/physics), presets
(GET /api/presets, GET / PUT / DELETE /api/presets/{name}), files (GET /api/export,
POST /api/import), robot_control (GET /api/robot, POST /api/robot/connect, push, start,
stop, estop, reset, disturb, record; GET /api/robot/telemetry, /api/robot/recording). Routers translate HTTP to the domain layer (session, store, export)
and back; ``errors`` maps the domain errors to status codes in one place. Every answer has a
response model (``json_models`` holds those of the domain's documents), errors the one
``ErrorBody``, so the OpenAPI spec types them all.
"""

from __future__ import annotations

from fastapi import FastAPI

from ..context import AppContext
from ...gait.params import GaitParams
from . import analysis, bodies, bounds, errors, files, health, params, physics, presets, robot, robot_control


def install_routers(app: FastAPI, ctx: AppContext) -> None:
    # What "reset" goes back to: the set the session holds before anyone changed it.
    if ctx.start_params is None:
        ctx.start_params, ctx.start_name = ctx.session.params, ctx.session.name
    errors.install(app)
    for module in (health, robot, bounds, params, analysis, physics, presets, files, robot_control):
        app.include_router(module.router, prefix="/api")
    bodies.install_schemas(app, GaitParams, params.LiveSetEnvelope, presets.PresetSave)
