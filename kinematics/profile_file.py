"""The robot profile file format (pydantic schema), and the conventions it names.

Every number in the file carries a ``source``: a table or section of the dissertation, or
``assumed: ...``. Lengths in m, angles in deg (the file only), masses in kg. Leg order
``LEGS`` and joint order ``JOINTS`` (Table 2.1) hold everywhere in the package.
:mod:`gaitdeck.kinematics.profile` builds the SI-unit value object from a validated file.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

LEGS: tuple[str, str] = ("right", "left")
JOINTS: tuple[str, ...] = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
LINK_SYMBOLS = ("l3", "l4", "l6")
#: Lateral side of each leg's hip in the pelvis frame (+1 is +y, left).
LEG_SIDE = {"right": -1.0, "left": 1.0}

Source = Annotated[str, Field(min_length=1, description="where the value comes from, or 'assumed: ...'")]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Scalar(_Strict):
    value: float = Field(allow_inf_nan=False)
    source: Source


class PositiveScalar(_Strict):
    value: float = Field(gt=0, allow_inf_nan=False)
    source: Source


def _all_finite(v):
    if not all(math.isfinite(x) for x in v):
        raise ValueError("must be finite numbers")
    return v


class Vec3(_Strict):
    value: tuple[float, float, float]
    source: Source

    _finite = field_validator("value")(_all_finite)


class Vec2(_Strict):
    value: tuple[float, float]
    source: Source

    _finite = field_validator("value")(_all_finite)


class PositiveVec3(Vec3):
    @field_validator("value")
    @classmethod
    def _positive(cls, v):
        if any(x <= 0 for x in v):
            raise ValueError("every component must be > 0")
        return v


def inertia_matrix(value) -> np.ndarray:
    """(3, 3) from a profile's inertia: (Ixx, Iyy, Izz) or (Ixx, Iyy, Izz, Ixy, Ixz, Iyz) [kg m^2]."""
    v = [float(x) for x in value]
    ixx, iyy, izz = v[:3]
    ixy, ixz, iyz = v[3:] if len(v) == 6 else (0.0, 0.0, 0.0)
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def inertia_problem(inertia: np.ndarray) -> str | None:
    """Why a (3, 3) inertia about a COM is not physical, or None: symmetric positive definite
    with principal moments obeying the triangle inequality (each <= the sum of the others)."""
    if not np.allclose(inertia, inertia.T, rtol=0, atol=1e-15 + 1e-9 * np.abs(inertia).max()):
        return "is not symmetric"
    moments = np.linalg.eigvalsh(inertia)
    if not moments[0] > 0:
        return f"is not positive definite (principal moments {', '.join(f'{m:.3g}' for m in moments)} kg m^2)"
    a, b, c = moments
    if c > a + b + 1e-9 * c:
        return (f"breaks the triangle inequality: principal moment {c:.3g} > {a:.3g} + {b:.3g} kg m^2 "
                "(no mass distribution has it)")
    return None


class Inertia(_Strict):
    """About the COM, in the axes the body's ``com`` is given in: 3 values (Ixx, Iyy, Izz, the
    axes principal) or 6 (Ixx, Iyy, Izz, Ixy, Ixz, Iyz, URDF's products of inertia) [kg m^2]."""

    value: Union[tuple[float, float, float], tuple[float, float, float, float, float, float]]
    source: Source

    _finite = field_validator("value")(_all_finite)

    @field_validator("value")
    @classmethod
    def _physical(cls, v):
        problem = inertia_problem(inertia_matrix(v))
        if problem:
            raise ValueError(problem)
        return v


LengthRef = Union[Literal["l3", "l4", "l6"], float]


class DHRow(_Strict):
    theta_offset_deg: float = Field(allow_inf_nan=False)
    alpha_deg: float = Field(allow_inf_nan=False)
    a: LengthRef
    d: LengthRef


class DHTable(_Strict):
    """The leg's D-H rows (Eq. 2.1), the foot frame's rotation (Eq. 2.8) and the IK that solves
    them: ``closed_form`` (section 2.2; the rows must be Table 2.1's chain) or ``numerical``
    (any rows with the hip yaw axis vertical: Newton's method, ``kinematics/leg_ik_numerical.py``;
    l3, l4, l6 are then the hip-knee, knee-ankle and ankle-sole distances, used for reach)."""

    source: Source
    solver: Literal["closed_form", "numerical"] = "closed_form"
    rows: list[DHRow] = Field(min_length=6, max_length=6)
    foot_rotation: tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]
    #: the left leg's own chain, where it is not the right one's (numerical legs with a lateral offset)
    left_rows: list[DHRow] | None = Field(default=None, min_length=6, max_length=6)
    left_foot_rotation: tuple[tuple[float, float, float], tuple[float, float, float],
                              tuple[float, float, float]] | None = None

    @field_validator("foot_rotation", "left_foot_rotation")
    @classmethod
    def _rotation(cls, v):
        if v is None:
            return v
        r = np.asarray(v, dtype=float)
        if not np.all(np.isfinite(r)) or not np.allclose(r @ r.T, np.eye(3), atol=1e-9) or np.linalg.det(r) < 0:
            raise ValueError("must be a proper rotation matrix (orthonormal, det +1)")
        return v

    @model_validator(mode="after")
    def _left(self):
        if (self.left_rows is None) != (self.left_foot_rotation is None):
            raise ValueError("left_rows: give left_rows and left_foot_rotation together")
        if self.left_rows is not None and self.solver != "numerical":
            raise ValueError("left_rows: a left leg of its own needs solver: numerical (the closed form solves "
                             "Table 2.1's chain, the same for both legs)")
        return self


class Links(_Strict):
    l3: PositiveScalar
    l4: PositiveScalar
    l6: PositiveScalar


class Sole(_Strict):
    length: PositiveScalar
    width: PositiveScalar
    center_offset: Vec2
    height: PositiveScalar


class JointLimit(_Strict):
    min_deg: float = Field(allow_inf_nan=False)
    max_deg: float = Field(allow_inf_nan=False)
    source: Source

    @model_validator(mode="after")
    def _order(self):
        if not self.min_deg < self.max_deg:
            raise ValueError(f"min_deg ({self.min_deg}) must be below max_deg ({self.max_deg})")
        return self


class Joints(_Strict):
    hip_yaw: JointLimit
    hip_roll: JointLimit
    hip_pitch: JointLimit
    knee: JointLimit
    ankle_pitch: JointLimit
    ankle_roll: JointLimit


class Body(_Strict):
    mass: PositiveScalar
    inertia: Inertia
    com: Vec3


class LegBody(Body):
    joint: Literal["hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll"]


class ServoModelSpec(_Strict):
    stall_torque: PositiveScalar
    stall_current: PositiveScalar
    rated_voltage: PositiveScalar
    no_load_speed_rpm: PositiveScalar
    standby_current: Scalar
    range_deg: PositiveScalar
    resolution_deg: PositiveScalar


class JointDrive(_Strict):
    model: str = Field(min_length=1)
    servos: int = Field(ge=1, le=4)
    gear_ratio: float = Field(gt=0, allow_inf_nan=False)
    source: Source


class JointDrives(_Strict):
    hip_yaw: JointDrive
    hip_roll: JointDrive
    hip_pitch: JointDrive
    knee: JointDrive
    ankle_pitch: JointDrive
    ankle_roll: JointDrive


class Actuators(_Strict):
    supply_voltage: PositiveScalar
    models: dict[str, ServoModelSpec] = Field(min_length=1)
    joints: JointDrives


class ServoRef(_Strict):
    """One servo of a joint. ``offset_deg``: the servo's angle from its centre tick [deg] when the
    joint is at 0 (Table 2.1); ``direction``: +1 if increasing servo ticks turn the joint the
    Table 2.1 positive way. ``model`` defaults to the joint's ``actuators.joints`` model."""

    id: int = Field(ge=0, le=252)  # 253 (1.0 only) and the broadcast ID 254 are left out
    direction: Literal[-1, 1]
    offset_deg: float = Field(allow_inf_nan=False)
    model: str | None = Field(default=None, min_length=1)


class LegServos(_Strict):
    hip_yaw: list[ServoRef] = Field(min_length=1)
    hip_roll: list[ServoRef] = Field(min_length=1)
    hip_pitch: list[ServoRef] = Field(min_length=1)
    knee: list[ServoRef] = Field(min_length=1)
    ankle_pitch: list[ServoRef] = Field(min_length=1)
    ankle_roll: list[ServoRef] = Field(min_length=1)


class LegsServos(_Strict):
    right: LegServos
    left: LegServos


class BusDefaults(_Strict):
    protocol: Literal[1, 2]
    baud: int = Field(gt=0)
    source: Source


class RegisterSetting(_Strict):
    """A control-table value the bus backend writes to every servo at bring-up and reads back."""

    value: int = Field(ge=0)
    source: Source


#: without a ``registers`` section: no return delay (the factory 500 us would wait out every reply)
DEFAULT_REGISTERS = {"return_delay_time": 0}


class ServoMapFile(_Strict):
    """Joint -> servos (Dynamixel ID, direction, offset), bus defaults, the servo speed limits and
    the control-table values set at every bring-up (``registers``: item name -> raw value)."""

    source: Source
    bus: BusDefaults
    stand_speed_rpm: float = Field(default=10.0, gt=0, allow_inf_nan=False)  # at the servo shaft
    walk_speed_rpm: float | None = Field(default=None, gt=0, allow_inf_nan=False)  # None: the servo's maximum
    registers: dict[str, RegisterSetting] | None = None  # None: DEFAULT_REGISTERS
    legs: LegsServos

    @field_validator("registers")
    @classmethod
    def _register_names(cls, v):
        for name in v or {}:
            if not name.replace("_", "").isalnum() or name != name.lower():
                raise ValueError(f"{name!r} is not a control-table item name (snake_case, e.g. cw_compliance_slope)")
        return v


class ImportedJoint(_Strict):
    """One leg joint of the source URDF: Table 2.1 angle = sign * URDF angle + offset_deg."""

    joint: str = Field(min_length=1)
    sign: Literal[-1, 1]
    offset_deg: float = Field(allow_inf_nan=False)


class ImportedLeg(_Strict):
    hip_yaw: ImportedJoint
    hip_roll: ImportedJoint
    hip_pitch: ImportedJoint
    knee: ImportedJoint
    ankle_pitch: ImportedJoint
    ankle_roll: ImportedJoint
    foot_link: str = Field(min_length=1)
    #: the foot link's pose in Table 2.1's foot frame (xyz [m], URDF rpy [rad])
    foot_xyz: tuple[float, float, float]
    foot_rpy: tuple[float, float, float]
    #: the hip centre (frame 0's origin) in the trunk link's frame [m]
    hip_centre: tuple[float, float, float]


class ImportedLegs(_Strict):
    right: ImportedLeg
    left: ImportedLeg


class Imported(_Strict):
    """Where an imported profile came from (``gaitdeck profile import``): the file, its trunk
    link (the pelvis frame's axes; its origin is the midpoint of the hip centres), how each
    leg joint maps onto Table 2.1, the stance of the joints outside the legs, the kinematics
    path, and what was assumed or warned about."""

    file: str = Field(min_length=1)
    robot: str
    trunk_link: str = Field(min_length=1)
    legs: ImportedLegs
    stance_deg: dict[str, float] = Field(default_factory=dict)
    kinematics: Literal["closed_form", "numerical"]
    kinematics_reason: str
    assumed: list[str] = Field(default_factory=list)
    warnings: list[str] = Field(default_factory=list)


class ProfileFile(_Strict):
    """The profile file as written (YAML or JSON)."""

    schema_version: Literal[1]
    name: str = Field(min_length=1)
    description: str = ""
    dh: DHTable
    links: Links
    hip_spacing: PositiveScalar
    sole: Sole
    joints: Joints
    bodies: dict[str, LegBody] = Field(min_length=1)
    upper_body: dict[str, Body] = Field(min_length=1)
    actuators: Actuators
    servo_map: ServoMapFile | None = None  # only the bus backends need it
    imported: Imported | None = None  # set by ``gaitdeck profile import``

    @model_validator(mode="after")
    def _cross_checks(self):
        for joint in JOINTS:
            drive = getattr(self.actuators.joints, joint)
            if drive.model not in self.actuators.models:
                raise ValueError(
                    f"actuators.joints.{joint}.model: unknown servo model {drive.model!r}; "
                    f"known: {sorted(self.actuators.models)}"
                )
            servo = self.actuators.models[drive.model]
            lim = getattr(self.joints, joint)
            joint_range = lim.max_deg - lim.min_deg
            allowed = servo.range_deg.value / drive.gear_ratio
            if joint_range > allowed + 1e-9:
                raise ValueError(
                    f"joints.{joint}: range {joint_range:.1f} deg exceeds what the {drive.model} "
                    f"can travel through a 1:{drive.gear_ratio:g} gear ({servo.range_deg.value:g} deg / "
                    f"{drive.gear_ratio:g} = {allowed:.1f} deg)"
                )
        if self.servo_map is not None:
            _check_servo_map(self)
        return self


def _check_servo_map(pf: ProfileFile) -> None:
    """Unique IDs, one entry per servo of ``actuators.joints``, known and consistent models.

    Whether the joint limits fit in each servo's range through its offset is the bus backend's
    check (it reports it and clamps), so that editing joint limits for the analysis alone never
    makes a profile unloadable.
    """
    seen: dict[int, str] = {}
    for leg in LEGS:
        for joint in JOINTS:
            where = f"servo_map.legs.{leg}.{joint}"
            refs = getattr(getattr(pf.servo_map.legs, leg), joint)
            drive = getattr(pf.actuators.joints, joint)
            if len(refs) != drive.servos:
                raise ValueError(f"{where}: {len(refs)} servo(s) listed, but actuators.joints.{joint}.servos "
                                 f"says {drive.servos}")
            for k, ref in enumerate(refs):
                here = f"{where}.{k}"
                if ref.id in seen:
                    raise ValueError(f"{here}.id: servo ID {ref.id} is already used by {seen[ref.id]}")
                seen[ref.id] = f"{leg}.{joint}"
                model = ref.model or drive.model
                if model not in pf.actuators.models:
                    raise ValueError(f"{here}.model: unknown servo model {model!r}; "
                                     f"known: {sorted(pf.actuators.models)}")
                if model != drive.model:
                    raise ValueError(f"{here}.model: {model!r} differs from actuators.joints.{joint}.model "
                                     f"{drive.model!r}, which the torque and speed analysis assumes")
