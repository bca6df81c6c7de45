"""Robot profile: the validated, SI-unit value object built from a profile file.

A profile holds the leg's D-H table (Table 2.1), link lengths, hip spacing, the sole
rectangle, masses (Table 5.1), inertias (Table 5.2), joint limits and the actuator model
(section 6.2), and optionally the servo map the bus backends use (joint -> Dynamixel IDs,
directions, offsets; bus protocol and baud rate). The file format is
:mod:`gaitdeck.kinematics.profile_file`; the default profile is ``profiles/charli2.yaml``.

Conventions used everywhere: pelvis frame x forward, y left, z up; leg order
``LEGS = ("right", "left")``; joint order ``JOINTS`` (Table 2.1); angles in rad inside the
package (deg only in the file).
"""

from __future__ import annotations

import copyreg
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from types import MappingProxyType

import numpy as np
from pydantic import ValidationError

from .documents import DocumentError, parse_document
from .errors import ProfileError
from .leg_fk import foot_pose_in_hip
from .profile_file import DEFAULT_REGISTERS, JOINTS, LEG_SIDE, LEGS, Links, ProfileFile, inertia_matrix


def _mapping_proxy(d: dict) -> MappingProxyType:
    return MappingProxyType(d)


# A profile's read-only maps pickle as what they are: a profile crosses to the engine's and the
# physics worker's processes (spawned) whole.
copyreg.pickle(MappingProxyType, lambda m: (_mapping_proxy, (dict(m),)))


__all__ = ["DEFAULT_REGISTERS", "JOINTS", "LEGS", "LEG_SIDE", "MIRROR_Y", "JointActuator", "MappedServo", "RigidBody",
           "RobotProfile", "ServoMap", "ServoModel", "default_profile", "load_profile", "profile_from_dict"]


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


#: the sagittal mirror (y -> -y): the left leg's bodies are the right leg's seen in it
MIRROR_Y = np.diag([1.0, -1.0, 1.0])


@dataclass(frozen=True)
class RigidBody:
    name: str
    mass_kg: float
    inertia_kg_m2: np.ndarray  # (3, 3) about the COM, in the axes of com_m's frame
    com_m: np.ndarray  # (3,) leg bodies: in frame 0 at zero pose; upper body: in the pelvis frame
    joint_index: int | None  # index into JOINTS for leg bodies, None for upper-body parts

    def mirrored(self) -> RigidBody:
        """The same body seen in the sagittal mirror: COM y and the products Ixy, Iyz negated."""
        return RigidBody(self.name, self.mass_kg, MIRROR_Y @ self.inertia_kg_m2 @ MIRROR_Y, MIRROR_Y @ self.com_m,
                         self.joint_index)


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
    ik_solver: str = "closed_form"  # or "numerical" (dh.solver)
    left_dh: np.ndarray | None = None  # (6, 4) the left leg's own rows (dh.left_rows); None: the right's
    left_foot_rotation: np.ndarray | None = None

    def dh_rows_of(self, leg: str) -> tuple[np.ndarray, np.ndarray]:
        """((6, 4) D-H rows theta_offset, alpha [rad], a, d [m]; (3, 3) the foot rotation) of a
        leg: the table's, or the left leg's own where its chain is not the right's (a lateral
        offset makes the mirrored chains differ)."""
        if leg != LEGS[0] and self.left_dh is not None:
            return self.left_dh, self.left_foot_rotation
        return np.column_stack([self.dh_theta_offset_rad, self.dh_alpha_rad, self.dh_a_m, self.dh_d_m]), \
            self.foot_rotation

    @property
    def legs_share_chain(self) -> bool:
        return self.left_dh is None

    @property
    def total_mass_kg(self) -> float:
        return 2 * sum(b.mass_kg for b in self.leg_bodies) + sum(b.mass_kg for b in self.upper_bodies)

    def leg_bodies_of(self, leg: str) -> tuple[RigidBody, ...]:
        """The bodies on one leg: ``leg_bodies`` as given (the right leg's) or, for the left
        leg, their mirror images (a robot's legs mirror each other; the D-H chain of Table 2.1
        lies in its own pitch plane, so the joint frames need no mirroring)."""
        return self.leg_bodies if leg == LEGS[0] else tuple(b.mirrored() for b in self.leg_bodies)

    @property
    def leg_length_m(self) -> float:
        """Hip origin to sole with the leg straight [m]."""
        return self.l3 + self.l4 + self.l6

    def hip_origin_in_pelvis(self, leg: str) -> np.ndarray:
        """(3,) position of a leg's hip origin frame 0 in the pelvis frame [m]."""
        return np.array([0.0, LEG_SIDE[leg] * self.hip_spacing_m / 2, 0.0])

    @cached_property
    def hip_origins_m(self) -> np.ndarray:
        """(2, 3) both hip origins in the pelvis frame, (right, left) [m] (read-only)."""
        out = np.array([self.hip_origin_in_pelvis(leg) for leg in LEGS])
        out.setflags(write=False)
        return out

    @cached_property
    def hip_y_m(self) -> np.ndarray:
        """(2,) the y of both hip origins in the pelvis frame, (right, left) [m] (read-only)."""
        out = np.ascontiguousarray(self.hip_origins_m[:, 1])
        out.setflags(write=False)
        return out

    @cached_property
    def max_joint_torque_nm(self) -> np.ndarray:
        """(6,) stall torque at each joint [N m]."""
        return np.array([a.max_torque_nm for a in self.actuators])

    @cached_property
    def max_joint_speed_rad_s(self) -> np.ndarray:
        """(6,) no-load speed at each joint [rad/s]."""
        return np.array([a.max_speed_rad_s for a in self.actuators])

    def sole_centre_of(self, leg: str) -> np.ndarray:
        """(2,) the sole's centre in a leg's foot frame [m]: ``sole_center_offset_m`` on the
        right foot, its mirror image (y negated) on the left."""
        cx, cy = self.sole_center_offset_m
        return np.array([cx, cy if leg == LEGS[0] else -cy])

    def sole_corners_in_foot(self) -> np.ndarray:
        """(2, 4, 2) each leg's sole rectangle corners in its foot frame, counter-clockwise [m]
        (right, left: the left sole the right one's mirror image)."""
        hl, hw = self.sole_length_m / 2, self.sole_width_m / 2
        out = []
        for leg in LEGS:
            cx, cy = self.sole_centre_of(leg)
            out.append([[cx + hl, cy + hw], [cx - hl, cy + hw], [cx - hl, cy - hw], [cx + hl, cy - hw]])
        return np.ascontiguousarray(out, dtype=float)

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
        return RigidBody(name, b.mass.value, inertia_matrix(b.inertia.value), np.array(b.com.value), joint_index)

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
        ik_solver=pf.dh.solver,
        left_dh=None if pf.dh.left_rows is None else np.array(
            [[math.radians(r.theta_offset_deg), math.radians(r.alpha_deg), _length(r.a, pf.links), _length(r.d, pf.links)]
             for r in pf.dh.left_rows]),
        left_foot_rotation=None if pf.dh.left_rows is None else np.array(pf.dh.left_foot_rotation, dtype=float),
    )
    if profile.ik_solver == "closed_form":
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
