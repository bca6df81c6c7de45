"""Robot profile: the file format and the validated, SI-unit value object built from it.

A profile holds the leg's D-H table (Table 2.1), link lengths, hip spacing, the sole
rectangle, masses (Table 5.1), inertias (Table 5.2), joint limits and the actuator model
(section 6.2), and optionally the servo map the bus backends use (joint -> Dynamixel IDs,
directions, offsets; bus protocol and baud rate). Every number in the file carries a ``source``:
a table or section of the dissertation, or ``assumed: ...``. The default profile is
``profiles/charli2.yaml``.

Conventions used everywhere: pelvis frame x forward, y left, z up; leg order
``LEGS = ("right", "left")``; joint order ``JOINTS`` (Table 2.1); angles in rad inside the
package (deg only in the file).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .documents import DocumentError, parse_document
from .errors import ProfileError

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


LengthRef = Union[Literal["l3", "l4", "l6"], float]


class DHRow(_Strict):
    theta_offset_deg: float = Field(allow_inf_nan=False)
    alpha_deg: float = Field(allow_inf_nan=False)
    a: LengthRef
    d: LengthRef


class DHTable(_Strict):
    source: Source
    rows: list[DHRow] = Field(min_length=6, max_length=6)
    foot_rotation: tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]

    @field_validator("foot_rotation")
    @classmethod
    def _rotation(cls, v):
        r = np.asarray(v, dtype=float)
        if not np.all(np.isfinite(r)) or not np.allclose(r @ r.T, np.eye(3), atol=1e-9) or np.linalg.det(r) < 0:
            raise ValueError("must be a proper rotation matrix (orthonormal, det +1)")
        return v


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
    inertia: PositiveVec3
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


@dataclass(frozen=True)
class ServoModel:
    """One servo type at the profile's supply voltage (datasheet scaled linearly in V)."""

    name: str
    stall_torque_nm: float  # at supply voltage [N m]
    no_load_speed_rad_s: float  # at supply voltage [rad/s]
    torque_constant_nm_per_a: float  # stall torque / stall current [N m / A]
    standby_current_a: float
    range_rad: float
    resolution_rad: float


@dataclass(frozen=True)
class JointActuator:
    """The drive of one leg joint: ``servos`` identical servos through a 1:``gear_ratio`` gear."""

    joint: str
    servo: ServoModel
    servos: int
    gear_ratio: float

    @property
    def max_torque_nm(self) -> float:
        """Stall torque at the joint [N m]: servos x stall x ratio (section 6.2.1)."""
        return self.servos * self.servo.stall_torque_nm * self.gear_ratio

    @property
    def max_speed_rad_s(self) -> float:
        """No-load speed at the joint [rad/s]."""
        return self.servo.no_load_speed_rad_s / self.gear_ratio


@dataclass(frozen=True)
class MappedServo:
    """One servo of the servo map, with its joint's gear ratio.

    The servo angle from its centre tick is ``offset_rad + direction * gear_ratio * joint_rad``.
    """

    id: int
    leg: str
    joint: str
    direction: int  # +1 or -1
    offset_rad: float  # servo angle at joint zero, from the centre tick [rad]
    model: str  # a key of actuators.models
    gear_ratio: float  # joint = servo / ratio

    @property
    def leg_index(self) -> int:
        return LEGS.index(self.leg)

    @property
    def joint_index(self) -> int:
        return JOINTS.index(self.joint)

    @property
    def name(self) -> str:
        """``"right.knee"``."""
        return f"{self.leg}.{self.joint}"

    def servo_rad(self, joint_rad):
        """Servo angle from its centre [rad] for a joint angle [rad] (scalars or arrays)."""
        return self.offset_rad + self.direction * self.gear_ratio * joint_rad

    def joint_rad(self, servo_rad):
        """Joint angle [rad] for a servo angle from its centre [rad]; inverse of :meth:`servo_rad`."""
        return self.direction * (servo_rad - self.offset_rad) / self.gear_ratio


@dataclass(frozen=True)
class ServoMap:
    """Which Dynamixel servos drive which joint, and how the bus is set up.

    ``servos`` in leg order, then JOINTS order, then the order of the file (both servos of a
    synchronized pair are consecutive).
    """

    protocol: int  # Dynamixel protocol 1 or 2
    baud_rate: int  # [bit/s]
    stand_speed_rad_s: float  # servo speed limit while moving to the stand pose [rad/s at the servo]
    walk_speed_rad_s: float | None  # speed limit for walking [rad/s at the servo]; None: the servo's maximum
    servos: tuple[MappedServo, ...]
    source: str
    #: control-table item -> raw value, written to every servo at bring-up and read back (in file order)
    registers: Mapping[str, int] = field(default_factory=lambda: MappingProxyType(dict(DEFAULT_REGISTERS)))

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(s.id for s in self.servos)

    def of_joint(self, leg: str, joint: str) -> tuple[MappedServo, ...]:
        return tuple(s for s in self.servos if s.leg == leg and s.joint == joint)

    def by_id(self, dxl_id: int) -> MappedServo:
        for s in self.servos:
            if s.id == dxl_id:
                return s
        raise KeyError(f"no servo with ID {dxl_id} in the servo map; IDs: {list(self.ids)}")

    def summary(self) -> dict:
        return {
            "protocol": self.protocol,
            "baud_rate": self.baud_rate,
            "stand_speed_rad_s": self.stand_speed_rad_s,
            "walk_speed_rad_s": self.walk_speed_rad_s,
            "servos": [{"id": s.id, "joint": s.name, "direction": s.direction, "offset_rad": s.offset_rad,
                        "model": s.model, "gear_ratio": s.gear_ratio} for s in self.servos],
            "registers": dict(self.registers),
            "source": self.source,
        }


def _servo_map(pf: ProfileFile) -> ServoMap | None:
    sm = pf.servo_map
    if sm is None:
        return None
    rpm = 2 * math.pi / 60
    servos = []
    for leg in LEGS:
        for joint in JOINTS:
            drive = getattr(pf.actuators.joints, joint)
            for ref in getattr(getattr(sm.legs, leg), joint):
                servos.append(MappedServo(ref.id, leg, joint, ref.direction, math.radians(ref.offset_deg),
                                          ref.model or drive.model, float(drive.gear_ratio)))
    registers = DEFAULT_REGISTERS if sm.registers is None else {k: r.value for k, r in sm.registers.items()}
    return ServoMap(protocol=sm.bus.protocol, baud_rate=sm.bus.baud, stand_speed_rad_s=sm.stand_speed_rpm * rpm,
                    walk_speed_rad_s=None if sm.walk_speed_rpm is None else sm.walk_speed_rpm * rpm,
                    servos=tuple(servos), source=sm.source, registers=MappingProxyType(dict(registers)))


@dataclass(frozen=True)
class RigidBody:
    name: str
    mass_kg: float
    inertia_diag_kg_m2: np.ndarray  # (3,) about the COM
    com_m: np.ndarray  # (3,) leg bodies: in frame 0 at zero pose; upper body: in the pelvis frame
    joint_index: int | None  # index into JOINTS for leg bodies, None for upper-body parts


@dataclass(frozen=True)
class RobotProfile:
    """Validated robot description in SI units. Build with :func:`load_profile`."""

    name: str
    description: str
    dh_theta_offset_rad: np.ndarray  # (6,)
    dh_alpha_rad: np.ndarray  # (6,)
    dh_a_m: np.ndarray  # (6,)
    dh_d_m: np.ndarray  # (6,)
    foot_rotation: np.ndarray  # (3, 3) Eq. 2.8
    l3: float
    l4: float
    l6: float
    hip_spacing_m: float
    sole_length_m: float
    sole_width_m: float
    sole_center_offset_m: np.ndarray  # (2,) in the foot frame
    foot_height_m: float
    joint_min_rad: np.ndarray  # (6,)
    joint_max_rad: np.ndarray  # (6,)
    leg_bodies: tuple[RigidBody, ...]
    upper_bodies: tuple[RigidBody, ...]
    actuators: tuple[JointActuator, ...]  # per joint, JOINTS order
    supply_voltage_v: float
    source_file: ProfileFile = field(repr=False, compare=False)
    servo_map: ServoMap | None = None  # joint -> Dynamixel servos; None if the profile has none

    @property
    def total_mass_kg(self) -> float:
        return 2 * sum(b.mass_kg for b in self.leg_bodies) + sum(b.mass_kg for b in self.upper_bodies)

    @property
    def leg_length_m(self) -> float:
        """Hip origin to sole with the leg straight [m]."""
        return self.l3 + self.l4 + self.l6

    def hip_origin_in_pelvis(self, leg: str) -> np.ndarray:
        """(3,) position of a leg's hip origin frame 0 in the pelvis frame [m]."""
        return np.array([0.0, LEG_SIDE[leg] * self.hip_spacing_m / 2, 0.0])

    @cached_property
    def max_joint_torque_nm(self) -> np.ndarray:
        """(6,) stall torque at each joint [N m]."""
        return np.array([a.max_torque_nm for a in self.actuators])

    @cached_property
    def max_joint_speed_rad_s(self) -> np.ndarray:
        """(6,) no-load speed at each joint [rad/s]."""
        return np.array([a.max_speed_rad_s for a in self.actuators])

    def sole_corners_in_foot(self) -> np.ndarray:
        """(4, 2) sole rectangle corners in the foot frame, counter-clockwise [m]."""
        cx, cy = self.sole_center_offset_m
        hl, hw = self.sole_length_m / 2, self.sole_width_m / 2
        return np.array([[cx + hl, cy + hw], [cx - hl, cy + hw], [cx - hl, cy - hw], [cx + hl, cy - hw]])

    def summary(self) -> dict:
        """JSON-ready description for the API and the dashboard."""
        return {
            "name": self.name,
            "description": self.description,
            "links_m": {"l3": self.l3, "l4": self.l4, "l6": self.l6},
            "hip_spacing_m": self.hip_spacing_m,
            "sole_m": {
                "length": self.sole_length_m,
                "width": self.sole_width_m,
                "center_offset": self.sole_center_offset_m.tolist(),
                "height": self.foot_height_m,
            },
            "legs": list(LEGS),
            "joints": [
                {
                    "name": j,
                    "min_rad": float(self.joint_min_rad[i]),
                    "max_rad": float(self.joint_max_rad[i]),
                    "max_speed_rad_s": self.actuators[i].max_speed_rad_s,
                    "max_torque_nm": self.actuators[i].max_torque_nm,
                    "servo": self.actuators[i].servo.name,
                    "servos": self.actuators[i].servos,
                    "gear_ratio": self.actuators[i].gear_ratio,
                }
                for i, j in enumerate(JOINTS)
            ],
            "masses_kg": {
                **{f"{b.name} (x2)": b.mass_kg for b in self.leg_bodies},
                **{b.name: b.mass_kg for b in self.upper_bodies},
                "total": self.total_mass_kg,
            },
            "supply_voltage_v": self.supply_voltage_v,
            "servo_map": self.servo_map.summary() if self.servo_map is not None else None,
        }


def _validation_error(e: ValidationError, prefix: str = "") -> ProfileError:
    err = e.errors()[0]
    loc = ".".join(str(p) for p in err["loc"])
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    # cross-field checks name their field at the start of the message ("joints.knee: ...")
    head, sep, rest = msg.partition(": ")
    if sep and " " not in head and "." in head:
        loc = f"{loc}.{head}" if loc else head
        msg = rest
    return ProfileError(prefix + loc, msg)


def _length(ref, links: Links) -> float:
    return float(getattr(links, ref).value) if isinstance(ref, str) else float(ref)


def profile_from_dict(data: dict) -> RobotProfile:
    """Validate a parsed profile document and build the SI value object.

    Raises :class:`ProfileError` naming the field and the reason.
    """
    if not isinstance(data, dict):
        raise ProfileError("", "a profile must be a mapping at the top level")
    try:
        pf = ProfileFile.model_validate(data)
    except ValidationError as e:
        raise _validation_error(e) from e

    models = {}
    for name, m in pf.actuators.models.items():
        scale = pf.actuators.supply_voltage.value / m.rated_voltage.value  # DC motor: torque, speed ~ V
        models[name] = ServoModel(
            name=name,
            stall_torque_nm=m.stall_torque.value * scale,
            no_load_speed_rad_s=m.no_load_speed_rpm.value * 2 * math.pi / 60 * scale,
            torque_constant_nm_per_a=m.stall_torque.value / m.stall_current.value,
            standby_current_a=m.standby_current.value,
            range_rad=math.radians(m.range_deg.value),
            resolution_rad=math.radians(m.resolution_deg.value),
        )
    actuators = tuple(
        JointActuator(j, models[getattr(pf.actuators.joints, j).model], getattr(pf.actuators.joints, j).servos,
                      getattr(pf.actuators.joints, j).gear_ratio)
        for j in JOINTS
    )

    def body(name: str, b, joint_index):
        return RigidBody(name, b.mass.value, np.array(b.inertia.value), np.array(b.com.value), joint_index)

    rows = pf.dh.rows
    profile = RobotProfile(
        name=pf.name,
        description=pf.description,
        dh_theta_offset_rad=np.radians([r.theta_offset_deg for r in rows]),
        dh_alpha_rad=np.radians([r.alpha_deg for r in rows]),
        dh_a_m=np.array([_length(r.a, pf.links) for r in rows]),
        dh_d_m=np.array([_length(r.d, pf.links) for r in rows]),
        foot_rotation=np.array(pf.dh.foot_rotation, dtype=float),
        l3=pf.links.l3.value,
        l4=pf.links.l4.value,
        l6=pf.links.l6.value,
        hip_spacing_m=pf.hip_spacing.value,
        sole_length_m=pf.sole.length.value,
        sole_width_m=pf.sole.width.value,
        sole_center_offset_m=np.array(pf.sole.center_offset.value),
        foot_height_m=pf.sole.height.value,
        joint_min_rad=np.radians([getattr(pf.joints, j).min_deg for j in JOINTS]),
        joint_max_rad=np.radians([getattr(pf.joints, j).max_deg for j in JOINTS]),
        leg_bodies=tuple(body(n, b, JOINTS.index(b.joint)) for n, b in pf.bodies.items()),
        upper_bodies=tuple(body(n, b, None) for n, b in pf.upper_body.items()),
        actuators=actuators,
        supply_voltage_v=pf.actuators.supply_voltage.value,
        source_file=pf,
        servo_map=_servo_map(pf),
    )
    _check_structure(profile)
    return profile


def _table_2_1_chain(profile: RobotProfile, q: np.ndarray) -> np.ndarray:
    """(N, 4, 4) foot pose of the Table 2.1 leg built joint by joint (axes z, x, y, y, y, x;
    l3 and l4 straight down, the sole l6 below the ankle), for the structure check."""
    def rot(axis, a):
        c, s = np.cos(a), np.sin(a)
        r = np.zeros(a.shape + (3, 3))
        i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
        k = 3 - i - j
        r[..., k, k] = 1.0
        r[..., i, i] = c
        r[..., j, j] = c
        r[..., j, i] = s
        r[..., i, j] = -s
        return r

    out = np.tile(np.eye(4), (q.shape[0], 1, 1))
    drops = (0.0, 0.0, 0.0, profile.l3, profile.l4, 0.0)
    for i, axis in enumerate("zxyyyx"):
        step = np.tile(np.eye(4), (q.shape[0], 1, 1))
        step[:, :3, :3] = rot(axis, q[:, i])
        step[:, 2, 3] = -drops[i]
        out = out @ step
    sole = np.eye(4)
    sole[2, 3] = -profile.l6
    return out @ sole


def _check_structure(profile: RobotProfile) -> None:
    """The closed-form IK of section 2.2 assumes Table 2.1's chain: check the D-H table is it.

    The profile's D-H FK must equal the Table 2.1 leg built joint by joint at random angles;
    a D-H table of another shape is refused rather than solved wrongly.
    """
    from .leg_fk import foot_pose_in_hip

    q = np.random.default_rng(7).uniform(-1.0, 1.0, size=(16, 6))
    err = np.abs(foot_pose_in_hip(profile, q) - _table_2_1_chain(profile, q)).max()
    if not err < 1e-9:
        raise ProfileError(
            "dh.rows",
            "this D-H table is not the chain of Table 2.1 (hip yaw z, hip roll x, hip pitch y, knee y, ankle pitch y, "
            f"ankle roll x with the l3, l4, l6 links) that the closed-form IK of section 2.2 solves (FK differs by {err:.3g})",
        )


def load_profile(path: str | Path | None = None) -> RobotProfile:
    """Load a profile from a YAML or JSON file; ``None`` loads the default CHARLI-2 profile."""
    if path is None:
        text = resources.files("gaitdeck.kinematics.profiles").joinpath("charli2.yaml").read_text()
        where = "charli2.yaml"
    else:
        p = Path(path)
        try:
            text = p.read_text()
        except OSError as e:
            raise ProfileError("", f"cannot read profile {p}: {e.strerror or e}") from e
        where = str(p)
    try:
        data = parse_document(text, "json" if str(where).endswith(".json") else "auto", what=f"profile {where}")
    except DocumentError as e:
        raise ProfileError(e.field, e.reason) from None
    return profile_from_dict(data)


_DEFAULT: RobotProfile | None = None


def default_profile() -> RobotProfile:
    """The shipped CHARLI-2 profile, loaded once."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = load_profile(None)
    return _DEFAULT
