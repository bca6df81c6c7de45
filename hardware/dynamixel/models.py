"""Control tables and motor data of the Dynamixel models gaitdeck drives or emulates.

Every address, size, access and initial value below is copied from the model's ROBOTIS e-manual
page (the ``source`` of each model); the motor data (stall torque, no-load speed, currents) from
the specification table of the same page, except the EX-106+'s, which the shipped CHARLI-2
profile holds (``actuators.models``, with its sources) and this module reads. Where the manual is
silent or contradicts itself the field's or model's ``note`` says what was chosen and why.

Units at this edge are the servo's raw units, named in the field (``unit``); the conversions to
SI (rad, rad/s, A, V) are methods of :class:`DynamixelModel`. Positions: tick ``center_tick`` is
0 rad, increasing ticks are counter-clockwise seen from the horn (the e-manual's convention),
which gaitdeck reads as the positive direction.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from types import MappingProxyType

from ...kinematics.documents import parse_document
from .errors import DynamixelError
from .packets import Protocol

__all__ = [
    "Access", "Area", "Field", "DynamixelModel", "UnknownModelError", "UnknownFieldError", "MODELS", "get_model",
    "EX_106_PLUS", "RX_64", "RX_28", "MX_106_2", "profile_entry",
]

RPM_TO_RAD_S = 2.0 * math.pi / 60.0


class Access(str, enum.Enum):
    R = "R"
    RW = "RW"


class Area(str, enum.Enum):
    EEPROM = "EEPROM"
    RAM = "RAM"


class UnknownModelError(DynamixelError, KeyError):
    def __init__(self, name: str, known: tuple[str, ...]):
        self.name = name
        self.known = known
        super().__init__(name, known)

    def __str__(self) -> str:
        return f"unknown servo model {self.name!r}; known models: {', '.join(self.known)}"


class UnknownFieldError(DynamixelError, KeyError):
    def __init__(self, model: str, name: str, known: tuple[str, ...]):
        self.model = model
        self.name = name
        self.known = known
        super().__init__(model, name, known)

    def __str__(self) -> str:
        return f"{self.model} has no control-table field {self.name!r}; fields: {', '.join(self.known)}"


@dataclass(frozen=True)
class Field:
    """One control-table item. ``initial`` None: the manual gives '-' (set at power-on from state)."""

    name: str
    address: int
    size: int
    access: Access
    area: Area
    initial: int | None = None
    lo: int | None = None  # allowed range of written values, where the manual gives one
    hi: int | None = None
    signed: bool = False
    unit: str = ""
    note: str = ""

    def __post_init__(self):  # the tables give access and area as their manual's words ("RW", "EEPROM")
        object.__setattr__(self, "access", Access(self.access))
        object.__setattr__(self, "area", Area(self.area))

    @property
    def end(self) -> int:
        return self.address + self.size

    @property
    def writable(self) -> bool:
        return self.access is Access.RW


@dataclass(frozen=True)
class DynamixelModel:
    """A servo model: its control table, position scale and motor line (DC-motor model).

    ``roles`` maps the generic names the emulator and the bridge use (``speed_limit``,
    ``present_current``, ``min_position``, ...) to this model's field names, because the two
    protocols name and place them differently.
    """

    name: str
    protocol: Protocol
    model_number: int
    fields: tuple[Field, ...]
    roles: Mapping[str, str]
    position_max_tick: int  # ticks 0 .. position_max_tick span position_range_deg
    position_range_deg: float
    speed_unit_rpm: float  # one raw unit of the speed registers
    no_load_speed_rpm: float  # at spec_voltage_v
    stall_torque_nm: float  # at spec_voltage_v
    stall_current_a: float  # at spec_voltage_v
    spec_voltage_v: float  # the voltage the motor data is given at
    standby_current_a: float
    baud_rates: Mapping[int, int]  # Baud Rate register value -> bit/s
    current_unit_a: float | None = None  # one raw unit of the current register, None: no current sensing
    current_zero_raw: int = 0  # raw value that means 0 A (512 on the EX-106+)
    firmware_version: int = 0  # the manual gives '-'; the emulator reports this
    supports_bulk_read: bool = False
    source: str = ""
    notes: tuple[str, ...] = ()

    # -- table lookup ------------------------------------------------------------------------

    @cached_property
    def _by_name(self) -> dict[str, Field]:
        return {f.name: f for f in self.fields}

    @cached_property
    def table_end(self) -> int:
        """One past the last defined address."""
        return max(f.end for f in self.fields)

    @cached_property
    def _by_byte(self) -> dict[int, Field]:
        return {a: f for f in self.fields for a in range(f.address, f.end)}

    def field(self, name_or_role: str) -> Field:
        """The field of that name, or of that role (``'speed_limit'``, ``'present_current'``...)."""
        f = self._by_name.get(name_or_role) or self._by_name.get(self.roles.get(name_or_role, ""))
        if f is None:
            raise UnknownFieldError(self.name, name_or_role, tuple(self._by_name) + tuple(self.roles))
        return f

    def has(self, name_or_role: str) -> bool:
        return name_or_role in self._by_name or self.roles.get(name_or_role, "") in self._by_name

    def field_at(self, address: int) -> Field | None:
        """The field that holds the byte at ``address`` (None for a gap in the table)."""
        return self._by_byte.get(address)

    # -- position ------------------------------------------------------------------------------

    @property
    def center_tick(self) -> int:
        return (self.position_max_tick + 1) // 2

    @property
    def ticks_per_rad(self) -> float:
        return self.position_max_tick / math.radians(self.position_range_deg)

    def ticks_to_rad(self, ticks: float) -> float:
        """Angle from the center tick [rad], positive counter-clockwise."""
        return (ticks - self.center_tick) / self.ticks_per_rad

    def rad_to_ticks(self, angle_rad: float) -> int:
        """Nearest tick of an angle from the center [rad], clamped to the position range."""
        return min(max(round(self.center_tick + angle_rad * self.ticks_per_rad), 0), self.position_max_tick)

    # -- speed, torque, current ------------------------------------------------------------------

    @property
    def no_load_speed_rad_s(self) -> float:
        return self.no_load_speed_rpm * RPM_TO_RAD_S

    @property
    def torque_constant_nm_per_a(self) -> float:
        """k_t = stall torque / stall current [N m / A] (the datasheet's pair)."""
        return self.stall_torque_nm / self.stall_current_a

    def speed_raw_to_rad_s(self, raw: float) -> float:
        return raw * self.speed_unit_rpm * RPM_TO_RAD_S

    def rad_s_to_speed_raw(self, speed_rad_s: float) -> int:
        return round(speed_rad_s / (self.speed_unit_rpm * RPM_TO_RAD_S))

    def current_raw_to_a(self, raw: int) -> float:
        """Current register -> signed current [A], positive when torquing counter-clockwise."""
        if self.current_unit_a is None:
            raise UnknownFieldError(self.name, "present_current", tuple(self._by_name))
        if self.protocol is Protocol.V1:
            # EX-106+ Sensed Current: 512 is 0 A; below 512 CCW, above 512 CW (e-manual text)
            return (self.current_zero_raw - raw) * self.current_unit_a
        return raw * self.current_unit_a

    def current_a_to_raw(self, current_a: float) -> int:
        if self.current_unit_a is None:
            raise UnknownFieldError(self.name, "present_current", tuple(self._by_name))
        steps = round(current_a / self.current_unit_a)
        if self.protocol is Protocol.V1:
            return min(max(self.current_zero_raw - steps, 0), 1023)
        return min(max(steps, -32768), 32767)

    def baud_of(self, register_value: int) -> int | None:
        """Bit rate of a Baud Rate register value; None if the manual lists no such value."""
        return self.baud_rates.get(register_value)

    def baud_register_for(self, bps: int) -> int:
        """The Baud Rate register value for a bit rate (within the manual's 3 % tolerance)."""
        best = min(self.baud_rates, key=lambda v: abs(self.baud_rates[v] - bps))
        if abs(self.baud_rates[best] - bps) > 0.03 * bps:
            raise ValueError(f"{self.name} has no baud rate near {bps} bit/s; "
                             f"it knows {sorted(set(self.baud_rates.values()))}")
        return best

    def initial_memory(self, size: int | None = None) -> bytearray:
        """A fresh control table with the manual's initial values (unknown '-' values are 0)."""
        mem = bytearray(size or self.table_end)
        for f in self.fields:
            if f.initial is not None:
                value = f.initial & ((1 << (8 * f.size)) - 1)
                mem[f.address:f.end] = value.to_bytes(f.size, "little")
        return mem


# ---------------------------------------------------------------------------------------------
# Protocol 1.0 models

_P1_BAUD = MappingProxyType({1: 1_000_000, 3: 500_000, 4: 400_000, 7: 250_000, 9: 200_000, 16: 115_200,
                             34: 57_600, 103: 19_200, 207: 9_600})  # e-manual Baud Rate (4) tables


def _p1_fields(*, position_max: int, ccw_initial: int, max_voltage_initial: int, punch_initial: int,
               drive_mode: bool, sensed_current: bool, voltage_range: tuple[int, int] | None) -> tuple[Field, ...]:
    vlo, vhi = voltage_range or (None, None)
    fields = [
        Field("model_number", 0, 2, "R", "EEPROM"),  # initial set per model below
        Field("firmware_version", 2, 1, "R", "EEPROM"),
        Field("id", 3, 1, "RW", "EEPROM", 1, 0, 253),
        Field("baud_rate", 4, 1, "RW", "EEPROM", 34, 0, 254, unit="see baud table"),
        Field("return_delay_time", 5, 1, "RW", "EEPROM", 250, 0, 254, unit="2 us"),
        Field("cw_angle_limit", 6, 2, "RW", "EEPROM", 0, 0, position_max, unit="tick"),
        Field("ccw_angle_limit", 8, 2, "RW", "EEPROM", ccw_initial, 0, position_max, unit="tick"),
    ]
    if drive_mode:
        fields.append(Field("drive_mode", 10, 1, "RW", "EEPROM", 0, note="dual (master/slave) and reverse mode bits; "
                         "stored, not emulated"))
    fields += [
        Field("temperature_limit", 11, 1, "RW", "EEPROM", 80, unit="degC"),
        Field("min_voltage_limit", 12, 1, "RW", "EEPROM", 60, vlo, vhi, unit="0.1 V"),
        Field("max_voltage_limit", 13, 1, "RW", "EEPROM", max_voltage_initial, vlo, vhi, unit="0.1 V"),
        Field("max_torque", 14, 2, "RW", "EEPROM", 1023, 0, 1023, unit="1/1023 of stall torque"),
        Field("status_return_level", 16, 1, "RW", "EEPROM", 2, 0, 2),
        Field("alarm_led", 17, 1, "RW", "EEPROM", 36),
        Field("shutdown", 18, 1, "RW", "EEPROM", 36),
        Field("torque_enable", 24, 1, "RW", "RAM", 0, 0, 1),
        Field("led", 25, 1, "RW", "RAM", 0, 0, 1),
        Field("cw_compliance_margin", 26, 1, "RW", "RAM", 1, 0, 255, unit="tick"),
        Field("ccw_compliance_margin", 27, 1, "RW", "RAM", 1, 0, 255, unit="tick"),
        Field("cw_compliance_slope", 28, 1, "RW", "RAM", 32, 0, 254),
        Field("ccw_compliance_slope", 29, 1, "RW", "RAM", 32, 0, 254),
        Field("goal_position", 30, 2, "RW", "RAM", None, 0, position_max, unit="tick"),
        Field("moving_speed", 32, 2, "RW", "RAM", None, 0, 2047, unit="0.111 rpm (0: no speed control)"),
        Field("torque_limit", 34, 2, "RW", "RAM", None, 0, 1023, unit="1/1023 of stall torque",
           note="initial value: Max Torque (14)"),
        Field("present_position", 36, 2, "R", "RAM", unit="tick"),
        Field("present_speed", 38, 2, "R", "RAM", unit="0.111 rpm, bit 10 = CW"),
        Field("present_load", 40, 2, "R", "RAM", unit="1/1023 of stall torque, bit 10 = CW"),
        Field("present_voltage", 42, 1, "R", "RAM", unit="0.1 V"),
        Field("present_temperature", 43, 1, "R", "RAM", unit="degC"),
        Field("registered", 44, 1, "R", "RAM", 0),
        Field("moving", 46, 1, "R", "RAM", 0),
        Field("lock", 47, 1, "RW", "RAM", 0, 0, 1, note="once 1, it stays 1 until power-off; the manual names no "
           "error for a write of 0, so the emulator answers it without one and keeps 1"),
        Field("punch", 48, 2, "RW", "RAM", punch_initial, 0, 1023),
    ]
    if sensed_current:
        fields.append(Field("sensed_current", 56, 2, "R", "RAM", unit="10 mA, 512 = 0 A, < 512 CCW"))
    return tuple(fields)


_P1_ROLES = MappingProxyType({
    "speed_limit": "moving_speed", "min_position": "cw_angle_limit", "max_position": "ccw_angle_limit",
    "present_voltage": "present_voltage", "registered": "registered", "present_speed": "present_speed",
})


def _with_initial(fields: tuple[Field, ...], **initial: int) -> tuple[Field, ...]:
    out = []
    for f in fields:
        if f.name in initial:
            f = Field(f.name, f.address, f.size, f.access, f.area, initial[f.name], f.lo, f.hi, f.signed, f.unit,
                      f.note)
        out.append(f)
    return tuple(out)


#: DynamixelModel field -> key of a profile's ``actuators.models`` entry (kinematics/profile.py)
_PROFILE_KEYS = {"stall_torque_nm": "stall_torque", "stall_current_a": "stall_current",
                 "spec_voltage_v": "rated_voltage", "no_load_speed_rpm": "no_load_speed_rpm",
                 "standby_current_a": "standby_current", "position_range_deg": "range_deg"}


def _profile_motor_data(model: str) -> dict[str, float]:
    """The motor data of ``model`` in the shipped profile (``charli2.yaml``, ``actuators.models``;
    the profile loader checks it), as :class:`DynamixelModel` fields."""
    text = resources.files("gaitdeck.kinematics.profiles").joinpath("charli2.yaml").read_text(encoding="utf-8")
    entry = parse_document(text, "yaml", what="charli2.yaml")["actuators"]["models"][model]
    return {name: float(entry[key]["value"]) for name, key in _PROFILE_KEYS.items()}


def profile_entry(model: DynamixelModel) -> dict:
    """The ``actuators.models`` entry of a profile for ``model``: its motor data, sourced to its e-manual."""
    source = f"ROBOTIS {model.name} e-manual ({model.source})"
    entry = {key: {"value": getattr(model, name), "source": source} for name, key in _PROFILE_KEYS.items()}
    entry["resolution_deg"] = {"value": model.position_range_deg / model.position_max_tick, "source": source}
    return entry


EX_106_PLUS = DynamixelModel(
    name="EX-106+",
    protocol=Protocol.V1,
    model_number=107,
    fields=_with_initial(_p1_fields(position_max=4095, ccw_initial=4095, max_voltage_initial=240, punch_initial=0,
                                    drive_mode=True, sensed_current=True, voltage_range=(50, 250)),
                         model_number=107),
    roles=MappingProxyType({**_P1_ROLES, "present_current": "sensed_current"}),
    position_max_tick=4095,
    speed_unit_rpm=0.111,
    **_profile_motor_data("EX-106+"),
    baud_rates=_P1_BAUD,
    current_unit_a=0.010,
    current_zero_raw=512,
    source="https://emanual.robotis.com/docs/en/dxl/ex/ex-106+/",
    notes=(
        "Resolution 0.06 deg over 0-251 deg and CCW Angle Limit initial 4095 give 4096 ticks over 251 deg; the "
        "manual's Goal/Present Position text (0-1023, 0.29 deg) is copied from the RX pages and is not used. "
        "Check the resolution on the real servo.",
        "Sensed Current (56): 512 = 0 A, 10 mA per unit, below 512 torquing CCW and above 512 CW, as the text says; "
        "the manual's second example contradicts the text (its sign is not verified on hardware).",
        "Return Delay Time (5) factory value 250 adds 500 us to every reply; set it to 0.",
    ),
)

def _rx(name: str, model_number: int, *, no_load_speed_rpm: float, stall_torque_nm: float,
        stall_current_a: float) -> DynamixelModel:
    """An RX-series servo: the RX e-manual pages share their control table but for the model number."""
    return DynamixelModel(
        name=name,
        protocol=Protocol.V1,
        model_number=model_number,
        fields=_with_initial(_p1_fields(position_max=1023, ccw_initial=1023, max_voltage_initial=190,
                                        punch_initial=32, drive_mode=False, sensed_current=False, voltage_range=None),
                             model_number=model_number),
        roles=_P1_ROLES,
        position_max_tick=1023,
        position_range_deg=300.0,
        speed_unit_rpm=0.111,
        no_load_speed_rpm=no_load_speed_rpm,
        stall_torque_nm=stall_torque_nm,
        stall_current_a=stall_current_a,
        spec_voltage_v=18.5,
        standby_current_a=0.050,
        baud_rates=_P1_BAUD,
        source=f"https://emanual.robotis.com/docs/en/dxl/rx/{name.lower()}/",
        notes=("No current sensing: Present Load (40) is the only effort feedback.",),
    )


RX_64 = _rx("RX-64", 64, no_load_speed_rpm=64.0, stall_torque_nm=5.3, stall_current_a=2.6)
RX_28 = _rx("RX-28", 28, no_load_speed_rpm=85.0, stall_torque_nm=3.7, stall_current_a=1.9)

# ---------------------------------------------------------------------------------------------
# Protocol 2.0 model

MX_106_2 = DynamixelModel(
    name="MX-106(2.0)",
    protocol=Protocol.V2,
    model_number=321,
    fields=(
        Field("model_number", 0, 2, "R", "EEPROM", 321),
        Field("model_information", 2, 4, "R", "EEPROM"),
        Field("firmware_version", 6, 1, "R", "EEPROM"),
        Field("id", 7, 1, "RW", "EEPROM", 1, 0, 252),
        Field("baud_rate", 8, 1, "RW", "EEPROM", 1, 0, 7, unit="see baud table"),
        Field("return_delay_time", 9, 1, "RW", "EEPROM", 250, 0, 254, unit="2 us"),
        Field("drive_mode", 10, 1, "RW", "EEPROM", 0, note="stored, not emulated"),
        Field("operating_mode", 11, 1, "RW", "EEPROM", 3, note="only 3 (position control) is emulated"),
        Field("secondary_id", 12, 1, "RW", "EEPROM", 255),
        Field("protocol_version", 13, 1, "RW", "EEPROM", 2),
        Field("homing_offset", 20, 4, "RW", "EEPROM", 0, signed=True, unit="tick"),
        Field("moving_threshold", 24, 4, "RW", "EEPROM", 10, unit="0.229 rpm"),
        Field("temperature_limit", 31, 1, "RW", "EEPROM", 80, 0, 100, unit="degC"),
        Field("max_voltage_limit", 32, 2, "RW", "EEPROM", 160, unit="0.1 V"),
        Field("min_voltage_limit", 34, 2, "RW", "EEPROM", 95, unit="0.1 V"),
        Field("pwm_limit", 36, 2, "RW", "EEPROM", 885),
        Field("current_limit", 38, 2, "RW", "EEPROM", 2047, 0, 2047, unit="3.36 mA"),
        Field("acceleration_limit", 40, 4, "RW", "EEPROM", 32767),
        Field("velocity_limit", 44, 4, "RW", "EEPROM", 360, unit="0.229 rpm"),
        Field("max_position_limit", 48, 4, "RW", "EEPROM", 4095, 0, 4095, unit="tick"),
        Field("min_position_limit", 52, 4, "RW", "EEPROM", 0, 0, 4095, unit="tick"),
        Field("shutdown", 63, 1, "RW", "EEPROM", 52),
        Field("torque_enable", 64, 1, "RW", "RAM", 0, 0, 1),
        Field("led", 65, 1, "RW", "RAM", 0, 0, 1),
        Field("status_return_level", 68, 1, "RW", "RAM", 2, 0, 2),
        Field("registered_instruction", 69, 1, "R", "RAM", 0),
        Field("hardware_error_status", 70, 1, "R", "RAM", 0),
        Field("velocity_i_gain", 76, 2, "RW", "RAM", 1920),
        Field("velocity_p_gain", 78, 2, "RW", "RAM", 100),
        Field("position_d_gain", 80, 2, "RW", "RAM", 0),
        Field("position_i_gain", 82, 2, "RW", "RAM", 0),
        Field("position_p_gain", 84, 2, "RW", "RAM", 850),
        Field("feedforward_2nd_gain", 88, 2, "RW", "RAM", 0),
        Field("feedforward_1st_gain", 90, 2, "RW", "RAM", 0),
        Field("bus_watchdog", 98, 1, "RW", "RAM", 0, note="stored, not emulated"),
        Field("goal_pwm", 100, 2, "RW", "RAM", None, signed=True),
        Field("goal_current", 102, 2, "RW", "RAM", None, signed=True, unit="3.36 mA"),
        Field("goal_velocity", 104, 4, "RW", "RAM", None, signed=True, unit="0.229 rpm"),
        Field("profile_acceleration", 108, 4, "RW", "RAM", 0),
        Field("profile_velocity", 112, 4, "RW", "RAM", 0, 0, 32767, unit="0.229 rpm (0: no limit)"),
        Field("goal_position", 116, 4, "RW", "RAM", None, signed=True, unit="tick"),
        Field("realtime_tick", 120, 2, "R", "RAM", unit="ms, wraps at 32767"),
        Field("moving", 122, 1, "R", "RAM", 0),
        Field("moving_status", 123, 1, "R", "RAM", 0),
        Field("present_pwm", 124, 2, "R", "RAM", signed=True),
        Field("present_current", 126, 2, "R", "RAM", signed=True, unit="3.36 mA"),
        Field("present_velocity", 128, 4, "R", "RAM", signed=True, unit="0.229 rpm"),
        Field("present_position", 132, 4, "R", "RAM", signed=True, unit="tick"),
        Field("velocity_trajectory", 136, 4, "R", "RAM", signed=True),
        Field("position_trajectory", 140, 4, "R", "RAM", signed=True),
        Field("present_input_voltage", 144, 2, "R", "RAM", unit="0.1 V"),
        Field("present_temperature", 146, 1, "R", "RAM", unit="degC"),
    ),
    roles=MappingProxyType({
        "speed_limit": "profile_velocity", "min_position": "min_position_limit", "max_position": "max_position_limit",
        "present_voltage": "present_input_voltage", "registered": "registered_instruction",
        "present_speed": "present_velocity", "present_current": "present_current",
    }),
    position_max_tick=4095,
    position_range_deg=360.0 * 4095 / 4096,  # 0.088 deg per tick, 4096 ticks per turn
    speed_unit_rpm=0.229,
    no_load_speed_rpm=45.0,
    stall_torque_nm=8.4,
    stall_current_a=5.2,
    spec_voltage_v=12.0,
    standby_current_a=0.100,
    baud_rates=MappingProxyType({0: 9_600, 1: 57_600, 2: 115_200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000,
                                 6: 4_000_000, 7: 4_500_000}),
    current_unit_a=0.00336,
    supports_bulk_read=True,
    source="https://emanual.robotis.com/docs/en/dxl/mx/mx-106-2/",
    notes=(
        "Motor data at the recommended 12 V: 8.4 N m stall at 5.2 A (1.615 N m/A), 45 rpm no load.",
        "EEPROM items can only be written with Torque Enable (64) = 0 (access error otherwise).",
        "Indirect addresses (168-251, 578-661) are not emulated.",
    ),
)

MODELS: Mapping[str, DynamixelModel] = MappingProxyType({m.name: m for m in (EX_106_PLUS, RX_64, RX_28, MX_106_2)})


def _key(name: str) -> str:
    return "".join(c for c in name.lower() if c.isalnum() or c == "+")


def get_model(name: str | DynamixelModel) -> DynamixelModel:
    """A model by name, forgiving case and punctuation (``'ex-106+'``, ``'EX106+'``, ``'mx-106(2.0)'``)."""
    if isinstance(name, DynamixelModel):
        return name
    wanted = _key(name)
    for model in MODELS.values():
        if _key(model.name) == wanted:
            return model
    raise UnknownModelError(name, tuple(MODELS))
