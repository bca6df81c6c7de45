"""The robot profile: GET /api/profile (its numbers) and GET /api/urdf (its model)."""

from __future__ import annotations

from fastapi import APIRouter, Depends
from fastapi.responses import Response

from ...gait.jsonable import to_jsonable
from ..context import AppContext
from ..export import safe_file_stem
from .deps import get_ctx

router = APIRouter(tags=["robot"])


@router.get("/profile")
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

