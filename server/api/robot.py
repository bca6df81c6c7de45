"""The robot profile: GET /api/profile (its numbers), GET /api/urdf (its model), and
POST /api/profile/import (a profile for another robot, from its URDF)."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import Response
from pydantic import Field

from ...gait.jsonable import to_jsonable
from ..context import AppContext
from ..export import safe_file_stem
from .deps import get_ctx
from .errors import error_responses
from .json_models import JsonFloat, ResponseModel

router = APIRouter(tags=["robot"])


class Links(ResponseModel):
    l3: float = Field(description="thigh [m] (Table 2.1)")
    l4: float = Field(description="shin [m]")
    l6: float = Field(description="ankle to sole [m]")


class Sole(ResponseModel):
    length: float = Field(description="[m]")
    width: float = Field(description="[m]")
    center_offset: list[float] = Field(description="sole centre from the ankle axis, x and y [m]")
    height: float = Field(description="ankle axis above the sole [m]")


class JointInfo(ResponseModel):
    name: str
    min_rad: float
    max_rad: float
    max_speed_rad_s: float
    max_torque_nm: float
    servo: str = Field(description="the servo model")
    servos: int = Field(description="servos driving the joint")
    gear_ratio: float


class MappedServoInfo(ResponseModel):
    id: int
    joint: str = Field(description="leg.joint")
    direction: int = Field(description="+1 or -1")
    offset_rad: float = Field(description="servo angle at joint zero, from the centre tick [rad]")
    model: str
    gear_ratio: float


class ServoMapInfo(ResponseModel):
    protocol: int = Field(description="Dynamixel protocol, 1 or 2")
    baud_rate: int
    stand_speed_rad_s: float
    walk_speed_rad_s: JsonFloat
    servos: list[MappedServoInfo]
    registers: dict[str, int] = Field(description="control-table values written at start-up")
    source: str = Field(description="where the map comes from")


class ProfileSummary(ResponseModel):
    """The robot profile (``RobotProfile.summary``), SI units, the unit in each key."""

    name: str
    description: str
    links_m: Links
    hip_spacing_m: float
    sole_m: Sole
    legs: list[str]
    joints: list[JointInfo] = Field(description="JOINTS order (Table 2.1)")
    masses_kg: dict[str, float] = Field(description="per body ('(x2)': one of each leg) and the total")
    supply_voltage_v: float
    servo_map: ServoMapInfo | None


@router.get("/profile", response_model=ProfileSummary)
def get_profile(ctx: AppContext = Depends(get_ctx)) -> dict:
    """Link lengths, hip spacing, sole size, joint names and limits, actuators and masses
    of the robot profile the server analyses with (SI units; the unit is in each key)."""
    return to_jsonable(ctx.profile.summary())


@router.get("/urdf", response_class=Response,
            responses={200: {"content": {"application/xml": {"schema": {"type": "string"}}},
                             "description": "the URDF (the model pinocchio uses)"}})
def get_urdf(ctx: AppContext = Depends(get_ctx)) -> Response:
    """The URDF of the profile: the same model pinocchio uses for COM and inverse dynamics."""
    if ctx.urdf is None:
        from ...kinematics.robot_model import urdf_from_profile

        ctx.urdf = urdf_from_profile(ctx.profile)
    urdf = ctx.urdf
    filename = safe_file_stem(ctx.profile.name, "robot") + ".urdf"
    return Response(urdf, media_type="application/xml",
                    headers={"Content-Disposition": f'inline; filename="{filename}"'})



# --- import -----------------------------------------------------------------------------

_XML_TYPES = ("application/xml", "text/xml", "application/urdf+xml")


class RobotImportDoc(ResponseModel):
    """What ``gaitdeck profile import`` prints, and the profile it writes."""

    robot: str
    trunk_link: str
    mass_kg: float
    legs: dict[str, dict[str, str]] = Field(description="per leg, each Table 2.1 role and the URDF joint found for it")
    kinematics: str = Field(description="closed_form or numerical")
    kinematics_reason: str
    links_m: Links
    hip_spacing_m: float
    sole_m: dict[str, float | list[float]]
    assumed: list[str] = Field(description="what the file lacks and the profile assumes")
    warnings: list[str]
    profile_file: str = Field(description="a file name for the profile")
    profile_yaml: str = Field(description="the profile, for gaitdeck serve --profile FILE")


async def _urdf_body(request: Request) -> bytes:
    from ..limits import MAX_BODY_BYTES
    from .errors import PayloadTooLargeError

    media = request.headers.get("content-type", "").split(";", 1)[0].strip().lower()
    if media not in _XML_TYPES:
        from ...kinematics.errors import InputError

        raise InputError("content-type", f"send the URDF as {', '.join(_XML_TYPES)} (got {media[:60]!r})")
    data = bytearray()
    async for chunk in request.stream():
        data += chunk
        if len(data) > MAX_BODY_BYTES:
            raise PayloadTooLargeError("", f"the URDF is larger than {MAX_BODY_BYTES} bytes; import a larger one "
                                           "with gaitdeck profile import on the command line")
    return bytes(data)


@router.post("/profile/import", response_model=RobotImportDoc, openapi_extra={"requestBody": {
    "required": True, "description": "the robot's URDF (plain XML; a xacro is expanded on the command line only)",
    "content": {t: {"schema": {"type": "string"}} for t in _XML_TYPES}}},
    responses=error_responses(413, 422))
def import_profile(body: bytes = Depends(_urdf_body),
                   filename: str = Query(default="robot.urdf", max_length=200, description="the file's name"),
                   ) -> dict:
    """A profile for your own robot from its URDF (``gaitdeck profile import``): the legs found
    whatever the joint names, masses, inertias, limits and the sole from the file, what the
    file lacks assumed. Nothing is stored: the answer holds the profile as YAML."""
    from ..robot_import import import_robot

    out = import_robot(body, filename)
    return {**to_jsonable(out.report), "profile_yaml": out.yaml_text}
