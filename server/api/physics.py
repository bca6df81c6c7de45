"""Physics in the loop over HTTP: POST /api/simulate (a set walked on the bridge's MuJoCo
robot) and GET /api/physics (the session's current set, walked after every change). Both run
in the physics worker process (``server/physics_service.py``), never in the server's own."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Body, Depends, Query
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict, Field

from ...gait.params import GaitParams
from ...gait.jsonable import to_jsonable
from ..context import AppContext
from .bodies import read_set_body
from .deps import get_ctx
from .errors import error_responses
from .json_models import ResponseModel

router = APIRouter(tags=["physics"])

MAX_WALK_S = 60.0


class SimulateRequest(BaseModel):
    """A set to walk in physics (a bare parameter set is accepted too)."""

    model_config = ConfigDict(extra="forbid")

    params: GaitParams | None = Field(default=None, description="the set; omitted: the session's current set")
    walk_s: float = Field(default=10.0, gt=0.0, le=MAX_WALK_S, allow_inf_nan=False,
                          description="simulated time of the set alone after its ramps [s]")
    robustness: bool = Field(default=False, description="also run the disturbance set (stage 2: ~1 s more), which "
                                                        "gives the three-valued verdict and the bridge gate's decision")


class SimulationDoc(ResponseModel):
    """A set judged in physics (``hardware/physics_verdict.Judgement.to_dict``)."""

    analytic: dict = Field(description="the analytic verdict: ok, stable, feasible, reasons, support_exchange")
    result: dict = Field(description="stage 1: walked, fell_at_s, fall_kind, fell_in, simulated_s, walk_started_s, "
                                     "distance_m / lateral_m and the planned ones, heading_drift_rad, peak torques "
                                     "and currents (measured and predicted, (2, 6)), comparison (COP vs ZMP RMS, "
                                     "COM RMS, the measured paths)")
    robustness: dict | None = Field(description="stage 2: survived, total, broken_by, outcomes; null if not run")
    verdict: dict = Field(description="value: walks_robustly, marginal, falls (null before stage 2); reasons")
    gate: dict | None = Field(description="the bridge gate's decision under its physics policy (null before stage 2)")
    agree: str | None = Field(description="agree / disagree: the analytic against the physics verdict")
    compute_ms: float = Field(description="the worker's time for this answer [ms]")
    session_version: int | None = Field(default=None, description="the session version simulated; null for a "
                                                                  "set from the body")


class PhysicsStateDoc(ResponseModel):
    """The physics of the session's set (``server/physics_service.PhysicsState``)."""

    version: int
    status: str = Field(description="waiting, stage1, stage2, done or error")
    report: SimulationDoc | None
    error: str | None
    latency_ms: dict = Field(description="from the change's analysis to each stage's report {stage1, stage2} [ms]")


OFF = "physics is off in this server (started with --no-physics)"


def _off() -> JSONResponse:
    """409, as a robot that is not connected: the server's state, not a failure."""
    return JSONResponse(status_code=409, content={"detail": OFF, "kind": "physics_off",
                                                  "errors": [{"field": "", "reason": OFF}]})


@router.post("/simulate", response_model=None, responses={200: {"model": SimulationDoc, "description": "the set "
                                                                "judged in physics"}, **error_responses(409, 422, 503)})
def simulate(body: Any = Body(default=None), ctx: AppContext = Depends(get_ctx)) -> JSONResponse:
    """Walk a set on the bridge's MuJoCo robot from stand, through the entry the engine plays,
    then ``walk_s`` alone: walked or fell (when, how), distance and heading against the plan,
    the measured COP and COM against the predicted ZMPs and COM, peak torques and currents;
    with ``robustness`` the disturbance set, the three-valued verdict (walks_robustly,
    marginal, falls) and the bridge gate's decision. The session is not changed. 409 when the
    server runs without physics; 503 when the worker does not answer in time."""
    got = read_set_body(body, SimulateRequest)
    request = got.wrapper if isinstance(got.wrapper, SimulateRequest) else SimulateRequest()
    params = got.params
    version = None
    if params is None:
        state = ctx.session.state()
        params, version = state.params, state.version
    service = ctx.physics
    if service is None:
        return _off()
    doc = service.simulate(params.model_dump(mode="json"), request.walk_s, request.robustness)
    doc["session_version"] = version
    return JSONResponse(to_jsonable(doc))


@router.get("/physics", response_model=None, responses={200: {"model": PhysicsStateDoc, "description": "the session "
                                                              "set's physics"}, **error_responses(409, 422, 503)})
def physics(version: int | None = Query(default=None, ge=0, description="wait for this session version's physics"),
            wait_s: float = Query(default=0.0, ge=0.0, le=30.0, allow_inf_nan=False,
                                  description="wait up to this long for it to be done [s]"),
            stage: int = Query(default=2, ge=1, le=2, description="1: wait for the nominal walk; 2: for the "
                                                                  "disturbance set too"),
            ctx: AppContext = Depends(get_ctx)) -> JSONResponse:
    """The physics of the session's set: status (waiting, stage1, stage2, done, error), the
    newest report and each stage's latency from the change's analysis."""
    service = ctx.physics
    if service is None:
        return _off()
    if wait_s > 0:
        want = ctx.session.state().version if version is None else version
        statuses = ("stage2", "done", "error") if stage == 1 else ("done", "error")
        state = service.wait_for(want, statuses, timeout=wait_s)
    else:
        state = service.state()
    return JSONResponse(to_jsonable(state.to_dict()))
