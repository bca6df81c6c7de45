"""The API's response models of the domain's JSON documents, derived from the domain's
dataclasses so that their fields are written once (in ``gait`` and ``kinematics``).

The documents go through :func:`gaitdeck.gait.jsonable.to_jsonable`, which writes a NaN or
an infinity as null: every float of them is :data:`JsonFloat`. The models forbid fields they
do not name, so a field the domain adds and the API does not declare fails the API tests
instead of leaving the OpenAPI spec behind.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, create_model

from ...gait.checks import GaitWarning, Summary
from ...gait.world import Footprint
from ...kinematics.actuators import EnergyRow

#: a float of a JSON document: null where the value is not finite (NaN, infinity)
JsonFloat = Annotated[float | None, Field(description="null where not finite")]


class ResponseModel(BaseModel):
    """Base of the response models: a field the model does not name is an error."""

    model_config = ConfigDict(extra="forbid")


def _json_type(hint: Any) -> Any:
    """The JSON type of a dataclass field: floats nullable, tuples as lists, dicts as objects."""
    if hint is float:
        return JsonFloat
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        rest = [a for a in args if a is not type(None)]
        if rest == [float]:
            return JsonFloat
        return typing.Union[tuple(_json_type(a) for a in args)]
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        return list[_json_type(args[0])]
    if hint is dict:
        return dict[str, Any]
    return hint


def model_of_dataclass(cls: type, name: str | None = None, **overrides: Any) -> type[ResponseModel]:
    """A response model with the public fields of the dataclass ``cls`` (as its ``to_dict`` writes
    them); ``overrides`` give a field's JSON type where the dataclass holds an array."""
    hints = typing.get_type_hints(cls)
    fields = {}
    for f in dataclasses.fields(cls):
        if f.name.startswith("_"):
            continue
        hint = overrides.get(f.name, _json_type(hints[f.name]))
        if f.default_factory is not dataclasses.MISSING:
            fields[f.name] = (hint, Field(default_factory=f.default_factory))
        else:
            fields[f.name] = (hint, ... if f.default is dataclasses.MISSING else f.default)
    return create_model(name or cls.__name__, __base__=ResponseModel, __doc__=cls.__doc__, __module__=__name__,
                        **fields)


def nested_list(depth: int, item: Any = JsonFloat) -> Any:
    """``depth`` nested JSON arrays of ``item``."""
    out = item
    for _ in range(depth):
        out = list[out]
    return out


SummaryModel = model_of_dataclass(Summary, "Summary")
WarningModel = model_of_dataclass(GaitWarning, "GaitWarning")
FootprintModel = model_of_dataclass(Footprint, "Footprint", corners=nested_list(2))
EnergyRowModel = model_of_dataclass(EnergyRow, "EnergyRow")


class EnergyTotal(ResponseModel):
    current_a: JsonFloat
    power_w: JsonFloat
    energy_j: JsonFloat


class Energy(ResponseModel):
    """Table 7.1 layout: average current, power and energy per joint (``rows``: one leg, the
    legs averaged; ``per_leg``: each leg), over ``window_s`` [s] at ``supply_voltage_v`` [V]."""

    window_s: JsonFloat
    supply_voltage_v: JsonFloat
    rows: list[EnergyRowModel]
    per_leg: dict[str, list[EnergyRowModel]]
    total: EnergyTotal
    mechanical_power_w: JsonFloat = Field(description="both legs, mean of sum |tau . omega| [W]")


#: the shape of each array of an analysed cycle (n samples; legs right, left; JOINTS order;
#: B bodies; as ``GaitResult`` holds them) and the type of its items
ARRAY_SHAPES: dict[str, tuple[str, Any]] = {
    "time_s": ("(n,) [s]", JsonFloat), "contact": ("(2, n)", bool), "stance": ("(n,) 0 right, 1 left, -1 none", int),
    "feet_in_walk": ("(2, n, 4) x, y, z, yaw in the walking frame [m, rad]", JsonFloat),
    "feet_in_world": ("(2, n, 4) [m, rad]", JsonFloat), "walk_in_world": ("(n, 3) x, y, yaw [m, rad]", JsonFloat),
    "pelvis_in_world": ("(n, 4, 4)", JsonFloat), "foot_pose_in_hip": ("(2, n, 4, 4)", JsonFloat),
    "joint_angles": ("(2, n, 6) [rad]", JsonFloat), "joint_velocities": ("(2, n, 6) [rad/s]", JsonFloat),
    "joint_accelerations": ("(2, n, 6) [rad/s^2]", JsonFloat), "joint_limit_excess": ("(2, n, 6) [rad]", JsonFloat),
    "body_positions": ("(n, B, 3) [m]", JsonFloat), "body_accelerations": ("(n, B, 3) [m/s^2]", JsonFloat),
    "com": ("(n, 3) [m] (Eq. 5.1)", JsonFloat), "com_acceleration": ("(n, 3) [m/s^2]", JsonFloat),
    "zmp_lipm": ("(n, 2) [m] (Eq. 4.5)", JsonFloat), "zmp_multimass": ("(n, 2) [m] (Eq. 4.3)", JsonFloat),
    "zmp_exact": ("(n, 2) [m] (Eq. 4.1)", JsonFloat),
    "support_hull": ("(n, 8, 2) [m] counter-clockwise, null padded", JsonFloat),
    "margin_lipm": ("(n,) [m], inside positive", JsonFloat), "margin_multimass": ("(n,) [m]", JsonFloat),
    "margin_exact": ("(n,) [m]", JsonFloat), "ground_force": ("(n, 3) [N]", JsonFloat),
    "contact_share": ("(2, n)", JsonFloat),
    "contact_cop": ("(2, n, 2) [m] each foot's centre of pressure, null off the ground", JsonFloat), "joint_torques": ("(2, n, 6) [N m]", JsonFloat),
    "available_torque": ("(2, n, 6) [N m] at the joint's speed", JsonFloat),
    "joint_current": ("(2, n, 6) [A]", JsonFloat),
    "phase_end_s": ("(E,) [s] both ends of every contact phase with a foot down (exact instants)", JsonFloat),
    "phase_end_margins": ("(3, E) [m] multi-mass, LIPM and exact ZMP margins there, under the phase's contact",
                          JsonFloat),
    "minimum_s": ("(R,) [s] the margins' lowest minima between samples (exact instants)", JsonFloat),
    "minimum_margins": ("(3, R) [m] multi-mass, LIPM and exact ZMP margins there", JsonFloat),
}


def array_fields() -> dict[str, Any]:
    """The arrays of an analysed cycle as model fields (``create_model`` form)."""
    return {name: (nested_list(_ndim(shape), item), Field(description=shape)) for name, (shape, item) in ARRAY_SHAPES.items()}


def _ndim(shape: str) -> int:
    """How many dimensions a shape such as ``"(2, n, 6) [rad]"`` has."""
    return len([d for d in shape[1:shape.index(")")].split(",") if d.strip()])


class AnalysisError(ResponseModel):
    """Why a set cannot be analysed (``server.session.error_info``): ``kind`` is
    ``unreachable_pose`` (with the leg, the time and the deficit), ``invalid_params`` (the
    field and the reason) or ``analysis_failed``."""

    kind: str
    message: str
    version: int | None = Field(default=None, description="the session version it is the error of")
    leg: str | None = None
    time_s: JsonFloat = None
    deficit_m: JsonFloat = None
    field: str | None = None
    reason: str | None = None
    errors: list[dict[str, Any]] | None = Field(default=None, description="every field error ({field, reason})")
