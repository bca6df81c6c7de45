"""``gaitdeck calibrate``: check one joint's servo directions (and offsets) on the real bus.

The joint's servos (both of a synchronized pair, in one sync write, so they never fight) are
moved by ``degrees`` at the joint in its Table 2.1 positive sense, at a low Torque Limit and the
servo map's stand speed; the command holds there and asks whether the joint moved the positive
way, then returns the servos to where they were and restores their Torque Limit, speed limit
and torque state. It prints the servo-map line to put in the profile: the directions flipped if
the answer was no, and with ``at_zero`` (the joint held at its zero pose, the leg straight) the
offsets measured now (``offset_deg`` = the servo angle from its centre tick at joint zero).

Nothing is written to the profile file itself (its comments and sources are the user's).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from ..kinematics.errors import InputError
from ..kinematics.profile import JOINTS, LEGS, RobotProfile
from .backends.base import BackendError
from .backends.bus_options import BusOptions
from .backends.dynamixel import DynamixelBackend
from .backends.dynamixel_port import load_sdk

__all__ = ["POSITIVE_SENSE", "CalibrationMove", "CalibrationResult", "calibrate_joint", "profile_line"]

#: what the Table 2.1 positive direction of each joint looks like on the robot
POSITIVE_SENSE = {
    "hip_yaw": "the toes turn to the robot's left",
    "hip_roll": "the foot moves to the robot's left (+y)",
    "hip_pitch": "the foot swings backward",
    "knee": "the knee flexes (the shin swings backward)",
    "ankle_pitch": "the toes go down",
    "ankle_roll": "the sole tilts, its left edge up",
}

MAX_DEGREES = 15.0  # at the joint: a check, not a motion


@dataclass(frozen=True)
class CalibrationResult:
    joint: str  # "right.knee"
    moved_positive: bool
    ids: tuple[int, ...]
    directions: tuple[int, ...]  # what the profile should say
    offsets_deg: tuple[float, ...]  # what the profile should say (measured with at_zero, else as before)
    line: str  # the servo-map line to put in the profile


def profile_line(joint_name: str, ids, directions, offsets_deg) -> str:
    """The servo_map.legs line of one joint, in the shipped profile's layout."""
    refs = ", ".join(f"{{id: {i}, direction: {d}, offset_deg: {o:g}}}" for i, d, o in zip(ids, directions, offsets_deg))
    return f"      {joint_name.split('.')[1] + ':':<12} [{refs}]"


def _parse_joint(joint: str) -> tuple[str, str]:
    leg, _, name = joint.partition(".")
    if leg not in LEGS or name not in JOINTS:
        raise InputError("--joint", f"{joint[:40]!r} is not LEG.JOINT with LEG one of {', '.join(LEGS)} and JOINT one "
                           f"of {', '.join(JOINTS)} (e.g. right.knee)")
    return leg, name


@dataclass(frozen=True)
class CalibrationMove:
    """One calibration move, checked where it is built (:class:`InputError` naming the option).

    joint: ``LEG.JOINT`` ("right.knee"); degrees: the move at the joint, Table 2.1 positive sense
    [deg], non-zero and at most ``MAX_DEGREES``; torque_limit: fraction of the stall torque
    (0.05-0.6: the joint must yield); at_zero: the joint is held at its zero pose (measure the
    offsets); settle_timeout_s: longest wait for each move [s]; servo_tolerance_deg: settled
    within this of each servo's goal, at the servo [deg].
    """

    joint: str
    degrees: float = 5.0
    torque_limit: float = 0.3
    at_zero: bool = False
    settle_timeout_s: float = 5.0
    servo_tolerance_deg: float = 0.3

    def __post_init__(self):
        _parse_joint(self.joint)
        if not (math.isfinite(self.degrees) and 0 < abs(self.degrees) <= MAX_DEGREES):
            raise InputError("--degrees", f"{self.degrees:g} must be non-zero and at most {MAX_DEGREES:g} deg at "
                             "the joint")
        if not 0.05 <= self.torque_limit <= 0.6:
            raise InputError("--torque-limit", f"{self.torque_limit:g} must be 0.05-0.6 of the stall torque (a low "
                             "limit: the joint must yield to a hand or an obstacle)")

    @property
    def leg(self) -> str:
        return _parse_joint(self.joint)[0]

    @property
    def name(self) -> str:
        """The joint's name in its leg ("knee")."""
        return _parse_joint(self.joint)[1]

    @property
    def delta_rad(self) -> float:
        return math.radians(self.degrees)

    @property
    def tolerance_rad(self) -> float:
        return math.radians(self.servo_tolerance_deg)


def calibrate_joint(profile: RobotProfile, device: str, move: CalibrationMove, *, confirm: Callable[[str], bool],
                    out: Callable[[str], None] = print, bus_options: BusOptions | None = None) -> CalibrationResult:
    """Move ``move.joint`` by ``move.degrees`` at its low torque limit, ask ``confirm(question)``, go
    back, and return the profile line. The bus :class:`BackendError`."""
    bus = DynamixelBackend(profile, device, bus_options)
    servos = [s for s in bus.servos if s.cfg.leg == move.leg and s.cfg.joint == move.name]
    if any(not s.model.has("torque_limit") for s in servos):
        raise BackendError(f"{move.joint}: calibration needs a Torque Limit register (Protocol 1.0 servos such as "
                           "the EX-106+)")
    port = bus.open_port()
    port.reply_timeout_ms = max(bus.reply_timeout_ms, bus.OPEN_REPLY_TIMEOUT_MS)
    try:
        return _run(bus, servos, move, confirm, out)
    finally:
        bus._close_port()


def _run(bus, servos, move: CalibrationMove, confirm, out):
    joint, name, delta_rad, torque_limit, at_zero = move.joint, move.name, move.delta_rad, move.torque_limit, move.at_zero
    settle_timeout_s, tolerance_rad = move.settle_timeout_s, move.tolerance_rad
    for s in servos:
        model_number, comm, _ = bus._txrx(bus._ph.ping, s.id, attempts=3)
        if comm != load_sdk().COMM_SUCCESS:
            raise BackendError(f"servo {s.id} ({joint}) does not answer on {bus.device} at {bus.baud} bit/s")
        if model_number != s.model.model_number:
            raise BackendError(f"servo {s.id} ({joint}) is model number {model_number}, the map says {s.model.name}")
    before = {s.id: {role: bus._read_value(s, role) for role in ("torque_enable", "torque_limit", "speed_limit",
                                                                  "present_position")} for s in servos}
    start = {i: v["present_position"] for i, v in before.items()}
    for s in servos:
        lo, hi = bus._read_value(s, "min_position"), bus._read_value(s, "max_position")
        target = s.ticks_of(s.joint_rad_of(start[s.id]) + delta_rad)
        if not lo <= target <= hi:
            raise BackendError(f"servo {s.id} ({joint}): moving {math.degrees(delta_rad):+g} deg needs tick "
                               f"{target:.0f}, outside its angle limits {lo}..{hi}; start from the middle of the range")
    offsets = [math.degrees(s.model.ticks_to_rad(start[s.id])) if at_zero else math.degrees(s.cfg.offset_rad)
               for s in servos]
    out(f"{joint}: servos {[s.id for s in servos]} at ticks {[start[s.id] for s in servos]}"
        + (f" (the joint at zero: offsets {[round(o, 1) for o in offsets]} deg)" if at_zero else ""))
    goals = {s.id: round(s.ticks_of(s.joint_rad_of(start[s.id]) + delta_rad)) for s in servos}
    try:
        for s in servos:  # no jump at torque on: goal = present first; low torque, slow
            bus._write(s, "torque_limit", round(torque_limit * 1023), "the calibration torque limit")
            bus._write(s, "speed_limit", bus._speed_raw(s, bus.servo_map.stand_speed_rad_s), "the stand speed")
        _sync_goals(bus, start)
        for s in servos:
            bus._write(s, "torque_enable", 1, "torque on")
        _sync_goals(bus, goals)
        reached = _wait_until(bus, servos, goals, settle_timeout_s, tolerance_rad)
        sense = POSITIVE_SENSE[name]
        moved = "" if reached else " (it did not get there: blocked, or the torque limit is too low)"
        positive = confirm(f"{joint} was moved {math.degrees(delta_rad):+g} deg{moved}. Did it move the positive way "
                           f"({'' if delta_rad > 0 else 'opposite to: '}{sense})?")
    finally:
        _sync_goals(bus, start)  # back to where it was, then the servos as they were
        _wait_until(bus, servos, start, settle_timeout_s, tolerance_rad)
        for s in servos:
            b = before[s.id]
            bus._write(s, "torque_enable", b["torque_enable"], "torque as before")
            bus._write(s, "speed_limit", b["speed_limit"], "the speed limit as before")
            bus._write(s, "torque_limit", b["torque_limit"], "the torque limit as before")
    directions = tuple(s.cfg.direction * (1 if positive else -1) for s in servos)
    line = profile_line(joint, [s.id for s in servos], directions, [round(o, 1) for o in offsets])
    changed = not positive or at_zero
    out(("Change" if changed else "Keep") + f" this line under servo_map.legs.{joint.split('.')[0]} in the profile:")
    out(line)
    return CalibrationResult(joint, positive, tuple(s.id for s in servos), directions,
                             tuple(round(o, 1) for o in offsets), line)


def _sync_goals(bus: DynamixelBackend, goals: dict[int, int]) -> None:
    bus._check_comm(bus._sync_write("goal_position", goals), "the calibration goals")


def _wait_until(bus, servos, goals, timeout_s, tolerance_rad) -> bool:
    deadline = time.monotonic() + timeout_s
    while True:
        far = [s for s in servos
               if abs(bus._read_value(s, "present_position") - goals[s.id]) / s.model.ticks_per_rad > tolerance_rad]
        if not far:
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
