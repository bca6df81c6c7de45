"""Robot-aware parameter bounds: GET /api/bounds (the live set) and POST /api/bounds (any set).

The schema's bounds are the outer limit; these are what the profile's legs reach standing
(:mod:`gaitdeck.gait.bounds`), the same ranges the dashboard's sliders offer.
"""

from __future__ import annotations

from fastapi import APIRouter, Body, Depends
from pydantic import BaseModel, Field

from ...gait.bounds import stance_bounds
from ...gait.params import GaitParams
from ..context import AppContext
from .deps import get_ctx
from .errors import error_responses

router = APIRouter(tags=["robot"])


class FieldBoundOut(BaseModel):
    field: str = Field(description="the parameter")
    unit: str = Field(description="m or rad")
    minimum: float = Field(description="lowest value the robot reaches with the other stance fields as they are")
    maximum: float = Field(description="highest value the robot reaches with the other stance fields as they are")
    min_reason: str = Field(description="what sets the minimum ('schema' when it is the schema's bound)")
    max_reason: str = Field(description="what sets the maximum ('schema' when it is the schema's bound)")
    schema_minimum: float = Field(description="the schema's bound (the outer limit)")
    schema_maximum: float = Field(description="the schema's bound (the outer limit)")


class BoundsOut(BaseModel):
    profile: str = Field(description="the robot profile the bounds are computed for")
    version: int | None = Field(description="the live set's version (GET); null for a posted set")
    bounds: dict[str, FieldBoundOut] = Field(
        description="per stance field (hip_height, stance_width, x_offset, torso_pitch): the reachable range "
                    "for the stance of the set (feet flat at their offsets), each with the other three held")


def bounds_doc(ctx: AppContext, params: GaitParams, version: int | None) -> BoundsOut:
    b = stance_bounds(params, ctx.profile)
    return BoundsOut(profile=ctx.profile.name, version=version,
                     bounds={k: FieldBoundOut(**v.to_dict()) for k, v in b.items()})


@router.get("/bounds")
def get_bounds(ctx: AppContext = Depends(get_ctx)) -> BoundsOut:
    """The robot-aware ranges of the live set's stance fields (what the dashboard's sliders offer)."""
    state = ctx.session.state()
    return bounds_doc(ctx, state.params, state.version)


@router.post("/bounds", responses=error_responses(422))
def post_bounds(params: GaitParams = Body(...), ctx: AppContext = Depends(get_ctx)) -> BoundsOut:
    """The robot-aware ranges of a given set's stance fields (the session is not changed)."""
    return bounds_doc(ctx, params, None)
