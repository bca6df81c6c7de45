"""Computation without changing the session: POST /api/analyze (a whole cycle) and
POST /api/ik (one foot pose)."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, Body, Depends, Query
from fastapi.responses import Response
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, create_model, model_validator

from ...gait.analysis import analyze
from ...gait.analysis_options import AnalysisOptions
from ...gait.params import GaitParams
from ...kinematics.leg_fk import foot_pose_in_hip
from ...kinematics.leg_ik import solve_leg_ik
from ...kinematics.profile import JOINTS
from ..context import AppContext
from ..files import analysis_options
from .bodies import YAML_FILE_SCHEMA, read_set_body
from .deps import get_ctx
from .errors import error_responses
from .json_models import (Energy, FootprintModel, ResponseModel, SummaryModel, WarningModel,
                          array_fields)

router = APIRouter(tags=["analysis"])

#: Sample rates the API accepts [Hz]: up to 1 kHz, i.e. at most 5 000 samples for the
#: slowest gait (0.2 Hz), about 20 MB of JSON. The engine takes more; use it from Python.
MIN_RATE_HZ, MAX_RATE_HZ = 10.0, 1000.0
RATE_DESCRIPTION = f"samples per second over the cycle [Hz] ({MIN_RATE_HZ:g} - {MAX_RATE_HZ:g}); default: the session's"


class AnalyzeRequest(BaseModel):
    """A parameter set to analyse and how to sample it (a bare parameter set is accepted too)."""

    model_config = ConfigDict(extra="forbid")

    params: GaitParams | None = Field(default=None, description="the set; omitted: the session's current set")
    sample_rate_hz: float | None = Field(default=None, ge=MIN_RATE_HZ, le=MAX_RATE_HZ, allow_inf_nan=False,
                                         description=RATE_DESCRIPTION)


ANALYZE_BODY = {
    "requestBody": {
        "required": False,
        "description": "a parameter set (bare, or the parameter file envelope), or {params, sample_rate_hz}, "
                       "or nothing for the session's current set; a YAML parameter file as application/yaml "
                       "(text/plain is refused, 415)",
        "content": {"application/yaml": {"schema": YAML_FILE_SCHEMA}, "application/json": {"schema": {"anyOf": [
            {"$ref": "#/components/schemas/GaitParams"},
            {"type": "object", "additionalProperties": False, "properties": {
                "params": {"$ref": "#/components/schemas/GaitParams"},
                "sample_rate_hz": {"type": "number", "minimum": MIN_RATE_HZ, "maximum": MAX_RATE_HZ,
                                   "description": RATE_DESCRIPTION}}},
        ]}}},
    }
}


class _CycleDoc(ResponseModel):
    profile: str = Field(description="the robot profile analysed with")
    params: GaitParams
    options: AnalysisOptions
    summary: SummaryModel
    warnings: list[WarningModel] = Field(description="located problems, each with its time, leg and joint")
    footprints: list[FootprintModel] = Field(description="where each foot stood, one per contact in the cycle")
    energy: Energy
    legs: list[str] = Field(description="the order of the leg axis")
    joint_names: list[str] = Field(description="the order of the joint axis (Table 2.1)")
    session_version: int | None = Field(description="the session version analysed; null for a set from the body")


#: what POST /api/analyze answers: ``GaitResult.to_dict`` with every array, and the version
CycleAnalysis = create_model("CycleAnalysis", __base__=_CycleDoc, __module__=__name__,
                             __doc__="Every array of one analysed cycle (n samples) with its summary.",
                             **array_fields())


def _body_to_request(body: Any) -> tuple[GaitParams | None, float | None]:
    """Dispatch the analyze body: nothing / {} / bare set / file envelope / AnalyzeRequest."""
    got = read_set_body(body, AnalyzeRequest)
    return got.params, getattr(got.wrapper, "sample_rate_hz", None)


# Documented, not validated on the way out: at 1 kHz the answer is ~6 MB, and validating it
# doubles the time the answer takes, so the document is written as it is, by pydantic's JSON
# writer (the fuzz test checks the answers against the spec).
_DOCUMENT = TypeAdapter(dict)


@router.post("/analyze", response_model=None, openapi_extra=ANALYZE_BODY,
             responses={200: {"model": CycleAnalysis, "description": "the analysed cycle"}, **error_responses(422)})
def analyze_cycle(body: Any = Body(default=None),
                  sample_rate_hz: float | None = Query(default=None, ge=MIN_RATE_HZ, le=MAX_RATE_HZ,
                                                       allow_inf_nan=False, description=RATE_DESCRIPTION),
                  ctx: AppContext = Depends(get_ctx)) -> Response:
    """The whole analysed cycle: time, feet poses, joint angles (Table 2.1 convention, JOINTS
    order, legs right then left), COM, the LIPM / multi-mass / exact ZMPs, margins,
    footprints, torques, currents, energy, summary and located warnings (every array of
    ``GaitResult``). The session is not changed. An unreachable foot pose is 422 with the
    leg, the time and the deficit."""
    params, rate = _body_to_request(body)
    if sample_rate_hz is not None:
        rate = sample_rate_hz if rate is None else rate  # the body wins over the query
    version = None
    if params is None:
        state = ctx.session.state()
        params, version = state.params, state.version
    result = analyze(params, ctx.profile, analysis_options(ctx, rate))
    doc = result.to_dict(arrays=True)
    doc["session_version"] = version  # the session version analysed, None for a set from the body
    return Response(_DOCUMENT.dump_json(doc), media_type="application/json")


# --- IK ----------------------------------------------------------------------------------

Metres = Annotated[float, Field(ge=-10.0, le=10.0, allow_inf_nan=False)]
Radians = Annotated[float, Field(ge=-4 * math.pi, le=4 * math.pi, allow_inf_nan=False)]
MatrixRow = Annotated[list[Annotated[float, Field(ge=-10.0, le=10.0, allow_inf_nan=False)]],
                      Field(min_length=4, max_length=4)]
ORTHONORMAL_TOL = 1e-6


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (fixed-axis x-y-z roll, pitch, yaw) [rad]."""
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


class IKRequest(BaseModel):
    """One foot pose of one leg, in that leg's hip origin frame 0 (x forward, y left, z up)."""

    model_config = ConfigDict(extra="forbid")

    leg: Literal["right", "left"] = Field(description="which leg")
    position: tuple[Metres, Metres, Metres] | None = Field(
        default=None, description="foot frame origin (at the sole) [x, y, z] in the hip frame 0 [m]")
    rpy: tuple[Radians, Radians, Radians] | None = Field(
        default=None, description="foot orientation [roll, pitch, yaw] [rad], R = Rz(yaw) Ry(pitch) Rx(roll); "
                                  "default 0 (sole flat, toes forward)")
    matrix: Annotated[list[MatrixRow], Field(min_length=4, max_length=4)] | None = Field(
        default=None, description="the pose as a 4x4 homogeneous transform (rows), instead of position + rpy")
    seed: tuple[Radians, Radians, Radians, Radians, Radians, Radians] | None = Field(
        default=None, description="joint angles [rad] to stay nearest to when several solutions are inside the "
                                  "limits (JOINTS order); default all zeros")

    @model_validator(mode="after")
    def _one_pose(self):
        if (self.position is None) == (self.matrix is None):
            raise ValueError("position: give either position (with optional rpy) or matrix")
        if self.matrix is not None and self.rpy is not None:
            raise ValueError("rpy: rpy goes with position, not with matrix")
        if self.matrix is not None:
            m = np.array(self.matrix, dtype=float)
            if np.abs(m[3] - [0.0, 0.0, 0.0, 1.0]).max() > ORTHONORMAL_TOL:
                raise ValueError("matrix.3: the last row of a homogeneous transform must be [0, 0, 0, 1]")
            r = m[:3, :3]
            err = float(np.abs(r.T @ r - np.eye(3)).max())
            if err > ORTHONORMAL_TOL or np.linalg.det(r) <= 0:
                raise ValueError(f"matrix: the rotation part must be orthonormal with determinant +1 "
                                 f"(|R^T R - I| = {err:.3g})")
        return self

    def pose(self) -> np.ndarray:
        if self.matrix is not None:
            return np.array(self.matrix, dtype=float)
        out = np.eye(4)
        out[:3, :3] = rpy_matrix(*(self.rpy or (0.0, 0.0, 0.0)))
        out[:3, 3] = self.position
        return out


class IKResponse(BaseModel):
    leg: str
    joint_names: list[str] = Field(description="JOINTS order (Table 2.1)")
    q_rad: list[float] = Field(description="joint angles [rad], Table 2.1 convention, JOINTS order")
    joints_rad: dict[str, float] = Field(description="the same angles by joint name [rad]")
    within_limits: bool
    limit_excess_rad: dict[str, float] = Field(description="distance beyond each joint limit [rad], 0 inside")
    fk_position_error_m: float = Field(description="|FK(q) - requested position| [m]: the check of the solution")


@router.post("/ik", response_model=IKResponse, responses=error_responses(422))
def inverse_kinematics(req: IKRequest, ctx: AppContext = Depends(get_ctx)) -> IKResponse:
    """Closed-form leg IK (section 2.2) of one foot pose: the solution inside the joint limits
    nearest the seed, or the one least outside with its excess. Out of the leg's reach: 422
    with the leg and the deficit."""
    pose = req.pose()
    seed = None if req.seed is None else np.array(req.seed, dtype=float)
    sol = solve_leg_ik(ctx.profile, pose[None], leg=req.leg, seed=seed)
    q, excess = sol.q[0], sol.limit_excess_rad[0]
    fk = foot_pose_in_hip(ctx.profile, q[None], req.leg)[0]
    return IKResponse(leg=req.leg, joint_names=list(JOINTS), q_rad=[float(v) for v in q],
                      joints_rad={j: float(q[k]) for k, j in enumerate(JOINTS)}, within_limits=sol.within_limits,
                      limit_excess_rad={j: float(excess[k]) for k, j in enumerate(JOINTS)},
                      fk_position_error_m=float(np.linalg.norm(fk[:3, 3] - pose[:3, 3])))
