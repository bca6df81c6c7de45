"""The robot bridge from the dashboard: GET /api/robot, connect, push, start, stop, e-stop,
reset, disturb, telemetry and the MCAP recording.

Thin: every call goes to the server's :class:`~gaitdeck.server.robot_link.RobotLink`, which
speaks the bridge protocol. A push sends the session's set unless the body carries one; the
bridge validates it again and answers accepted (applied at the next cycle boundary) or
refused: 422 when the set fails its checks (with the reasons; the robot goes on with what it
walks), 409 when the robot's state or the lease is why (an e-stop, fault or fall; the motion
changed during the check; the lease went to another client). A start, stop or reset the robot
does not carry out in its state is a 409 with the engine's reason (a start with nothing pushed,
during an e-stop, fault or fall, or while it stands down). Every 409 body carries ``kind``
(``state``, ``lease``, ``not_connected``, ``recording``) and the reasons in ``errors``.
"""

from __future__ import annotations

import math
from typing import Any

from fastapi import APIRouter, Body, Depends, Query
from fastapi.responses import FileResponse
from pydantic import BaseModel, ConfigDict, Field, ValidationError, create_model, field_validator

from ...gait.jsonable import to_jsonable
from ...gait.params import GaitParams
from ...hardware.telemetry_sample import SHAPES as TELEMETRY_SHAPES
from ..context import AppContext
from ..robot_link import RobotLink, RobotLinkError
from .deps import get_ctx
from .errors import error_responses
from .json_models import EnergyRowModel, JsonFloat, ResponseModel, nested_list

router = APIRouter(prefix="/robot", tags=["robot bridge"])


class ConnectRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    url: str | None = Field(default=None, max_length=500, description="ws://HOST:PORT of a bridge; omitted: the built-in simulated robot")
    token: str | None = Field(default=None, max_length=200, description="the bridge's token (the content of its token file)")
    backend: str = Field(default="physics", pattern="^(physics|servo-sim)$",
                         description="backend of the built-in bridge (when no url is given)")


class PushRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    params: GaitParams | None = Field(default=None, description="the set to push; omitted: the session's current set")
    version: str | None = Field(default=None, min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.:+-]+$",
                                description="version id the bridge acknowledges when applied; omitted: generated")


class DisturbRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    impulse_n_s: tuple[float, float, float] = Field(default=(0.0, 15.0, 0.0),
                                                    description="impulse on the torso in the world frame [N s] (physics only)")

    @field_validator("impulse_n_s")
    @classmethod
    def _finite(cls, v):
        if not all(math.isfinite(x) and abs(x) <= 200.0 for x in v):
            raise ValueError("each component must be finite and at most 200 N s")
        return v


class RecordRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    record: bool = Field(description="true starts recording telemetry to MCAP, false finishes the file")


# --- answers ---------------------------------------------------------------------------
# What the bridge sends is checked where it arrives (``robot_link``), not here: its status, loop
# timing, verdicts and events are the bridge's documents (objects); a telemetry sample has the
# fields ``robot_link`` checks (``hardware.telemetry_sample.SHAPES``) and may carry more.

class _OpenModel(BaseModel):
    model_config = ConfigDict(extra="allow")


#: one control tick as the bridge sends it: time, phase, state and the shaped fields
TelemetrySample = create_model(
    "TelemetrySample", __base__=_OpenModel, __module__=__name__,
    __doc__="One control tick of the robot (SI units; (2, 6): legs right, left by JOINTS). More fields may come.",
    t=(float, Field(description="engine time [s]")),
    phase=(JsonFloat, Field(default=None, description="where in the gait cycle, [0, 1)")),
    state=(str | None, Field(default=None, description="the engine's state")),
    **{key: (nested_list(len(shape)) | None, Field(default=None, description=" x ".join(map(str, shape))))
       for key, shape in TELEMETRY_SHAPES.items()})


class MeasuredEnergy(ResponseModel):
    """Measured currents over the last window in the Table 7.1 layout (one leg, the mean of both)."""

    window_s: JsonFloat
    supply_voltage_v: JsonFloat
    rows: list[EnergyRowModel]
    total_current_a: JsonFloat
    total_power_w: JsonFloat
    total_energy_j: JsonFloat


class RecordingInfo(ResponseModel):
    path: str
    messages: int


class RobotState(ResponseModel):
    """The link to the bridge and what the bridge said last (``RobotLink.status``)."""

    connected: bool
    url: str | None
    builtin: bool = Field(description="the built-in simulated robot")
    backend: str | None = Field(description="the bridge's backend (dynamixel, servo-sim, physics)")
    error: str | None = Field(description="why the link is down")
    rtt_ms: JsonFloat = Field(description="round trip to the bridge [ms]")
    bridge: dict[str, Any] = Field(description="the bridge's status (state, applied version, lease, faults)")
    loop: dict[str, Any] = Field(description="the engine loop's timing")
    last_verdict: dict[str, Any] | None = Field(description="the bridge's answer to the last push")
    recording: RecordingInfo | None = Field(description="the recording under way")
    last_recording: str | None = Field(description="the last finished recording's file")
    events: list[dict[str, Any]] = Field(description="the bridge's last events")
    reconnecting: bool
    reconnects: int = Field(description="links re-established by themselves")
    bad_samples: int = Field(description="malformed telemetry samples dropped")
    bad_sample_reason: str | None
    link: dict[str, Any] = Field(description="the link process's heartbeat statistics")
    builtin_pid: int | None
    latest: TelemetrySample | None = Field(description="the latest telemetry sample")
    measured_energy: MeasuredEnergy | None


class Telemetry(ResponseModel):
    samples: list[TelemetrySample] = Field(description="every control tick of the last seconds")
    loop: dict[str, Any] = Field(description="the engine loop's timing")


class PushVerdict(_OpenModel):
    """The bridge's verdict on an accepted push (with the summary and changes it checked,
    and when the set applies)."""

    type: str | None = Field(default=None, description="'accepted'")
    accepted: bool | None = None
    version: str | None = Field(default=None, description="the version the bridge acknowledges when applied")
    reasons: list[str] | None = None


def get_robot(ctx: AppContext = Depends(get_ctx)) -> RobotLink:
    return ctx.robot_link()


def _state(robot: RobotLink, seconds: float = 0.0) -> dict:
    doc = robot.status()
    samples = robot.telemetry(seconds) if seconds > 0 else robot.telemetry(0.0)[-1:]
    doc["latest"] = samples[-1] if samples else None
    doc["measured_energy"] = robot.measured_energy()
    return to_jsonable(doc)


ERRORS = error_responses(409, 422, 503)


@router.get("", response_model=RobotState, response_model_exclude_unset=True, responses=ERRORS)
def robot_status(robot: RobotLink = Depends(get_robot)) -> dict:
    """Link health, the bridge's status (state, applied version, lease, faults), loop timing,
    the latest telemetry sample and the measured energy table (Table 7.1 layout)."""
    return _state(robot)


@router.post("/connect", response_model=RobotState, response_model_exclude_unset=True, responses=ERRORS)
def connect(req: ConnectRequest | None = Body(default=None), robot: RobotLink = Depends(get_robot)) -> dict:
    """Connect to a bridge (url + token) or, with no url, start the built-in simulated robot."""
    req = req or ConnectRequest()
    if req.url is None:
        robot.start_builtin(req.backend)
    else:
        if not req.token:
            raise RobotLinkError("auth", "a remote bridge needs its token", field="token")
        robot.connect(req.url, req.token)
    return _state(robot)


@router.post("/push", response_model=PushVerdict, response_model_exclude_unset=True, responses=ERRORS)
def push(req: PushRequest | None = Body(default=None), robot: RobotLink = Depends(get_robot),
         ctx: AppContext = Depends(get_ctx)) -> dict:
    """Push a set (default: the session's). 200 with the verdict when accepted; 422 with the
    bridge's reasons when the set fails its checks; 409 when the robot's state (e-stop, fault,
    fall, its motion changed during the check) or the lease (held by another client, or taken
    during the check) refused it. Nothing changes on the robot when refused."""
    req = req or PushRequest()
    params = req.params if req.params is not None else ctx.session.params
    verdict = to_jsonable(robot.push(params, req.version))
    try:  # a remote bridge's answer: one that does not read is the link's fault, not a 500
        PushVerdict.model_validate(verdict)
    except ValidationError as e:
        first = e.errors()[0]
        where = ".".join(str(x) for x in first["loc"]) or "verdict"
        raise RobotLinkError("link", f"the bridge's verdict does not read: {where}: {first['msg']}"[:200],
                             field=where) from None
    return verdict


@router.post("/start", response_model=RobotState, response_model_exclude_unset=True, responses=ERRORS)
def start(robot: RobotLink = Depends(get_robot)) -> dict:
    """Start walking the pushed set (ramped in from the stand pose). 409 with the engine's reason
    when it does not: nothing pushed (or the pushed set was abandoned), an e-stop, fault or fall
    (reset first), or a stand-down under way; the lease held by another client."""
    robot.start()
    return _state(robot)


@router.post("/stop", response_model=RobotState, response_model_exclude_unset=True, responses=ERRORS)
def stop(robot: RobotLink = Depends(get_robot)) -> dict:
    """Finish the cycle, then stand (a robot that does not walk: nothing to do, 200)."""
    robot.stop()
    return _state(robot)


@router.post("/estop", response_model=RobotState, response_model_exclude_unset=True, responses=ERRORS)
def estop(robot: RobotLink = Depends(get_robot)) -> dict:
    """E-stop: from the next tick the goals leave the gait and go to the stand pose at the
    servos' speed limit (torque stays on). Held until reset."""
    robot.estop()
    return _state(robot)


@router.post("/reset", response_model=RobotState, response_model_exclude_unset=True, responses=ERRORS)
def reset(robot: RobotLink = Depends(get_robot)) -> dict:
    """Clear an e-stop, a fault or a fall (physics: the robot is stood up again)."""
    robot.reset()
    return _state(robot)


@router.post("/disturb", response_model=RobotState, response_model_exclude_unset=True, responses=ERRORS)
def disturb(req: DisturbRequest | None = Body(default=None), robot: RobotLink = Depends(get_robot)) -> dict:
    """Push the simulated robot's torso (an impulse, as in Fig. 7.15). Physics only."""
    req = req or DisturbRequest()
    robot.disturb(req.impulse_n_s)
    return _state(robot)


@router.get("/telemetry", response_model=Telemetry, response_model_exclude_unset=True, responses=ERRORS)
def telemetry(seconds: float = Query(default=5.0, ge=0.0, le=60.0, allow_inf_nan=False,
                                     description="how many seconds of samples [s]"),
              robot: RobotLink = Depends(get_robot)) -> dict:
    """The last seconds of telemetry samples (every control tick)."""
    return to_jsonable({"samples": robot.telemetry(seconds), "loop": robot.loop})


@router.post("/record", response_model=RobotState, response_model_exclude_unset=True, responses=ERRORS)
def record(req: RecordRequest, robot: RobotLink = Depends(get_robot)) -> dict:
    """Start or finish recording telemetry, events and pushes to an MCAP file."""
    if req.record:
        robot.start_recording()
    else:
        robot.stop_recording()
    return _state(robot)


@router.get("/recording", response_class=FileResponse, responses={
    200: {"content": {"application/octet-stream": {}}, "description": "the MCAP file"}, **error_responses(404, 409)})
def recording(robot: RobotLink = Depends(get_robot)):
    """The last finished recording (MCAP; Foxglove opens it)."""
    if robot.last_recording is None or not robot.last_recording.exists():
        if robot.recording:
            raise RobotLinkError("recording", "a recording is running: finish it first (POST /api/robot/record "
                                              "with record false)", field="record")
        raise RobotLinkError("not_recorded", "nothing recorded yet (POST /api/robot/record with record true)")
    path = robot.last_recording
    return FileResponse(path, media_type="application/octet-stream", filename=path.name)
