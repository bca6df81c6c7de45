"""The runtime state of one mapped servo on the real bus: its reads, goal, misses and errors.

Joint <-> servo: ``offset + direction * gear_ratio * joint`` at the servo
(:class:`~gaitdeck.kinematics.profile.MappedServo`), in ticks of the model's resolution.
"""

from __future__ import annotations

from dataclasses import dataclass

from ...kinematics.profile import MappedServo
from ..dynamixel.models import DynamixelModel, Field

@dataclass(frozen=True)
class ServoRead:
    """One READ: a block of the control table and where position / current sit in it."""

    address: int
    length: int
    position: Field
    current: Field | None

    def value(self, data: list[int], f: Field) -> int:
        off = f.address - self.address
        return int.from_bytes(bytes(data[off:off + f.size]), "little", signed=f.signed)


def reads_of(model: DynamixelModel) -> tuple[ServoRead, ServoRead]:
    """(position only, position + current) reads of a model (the same when it senses no current)."""
    pos = model.field("present_position")
    only = ServoRead(pos.address, pos.size, pos, None)
    if model.current_unit_a is None or not model.has("present_current"):
        return only, only
    cur = model.field("present_current")
    lo, hi = min(pos.address, cur.address), max(pos.end, cur.end)
    return only, ServoRead(lo, hi - lo, pos, cur)


class ServoState:
    """Runtime state of one mapped servo."""

    def __init__(self, cfg: MappedServo, model: DynamixelModel):
        self.cfg = cfg
        self.model = model
        self.id = cfg.id
        self.lo_tick = 0
        self.hi_tick = model.position_max_tick
        self.goal_tick = model.center_tick
        self.misses = 0  # consecutive reads without a valid reply
        self.corrupt = 0  # of those, corrupt replies
        self.next_poll_s = 0.0
        self.last_reply_s = 0.0  # when it last answered with valid data [s, backend clock]
        self.error = 0  # last status error byte seen
        self.read_pos, self.read_cur = reads_of(model)

    def joint_rad_of(self, ticks: int) -> float:
        return self.cfg.joint_rad(self.model.ticks_to_rad(ticks))

    def ticks_of(self, joint_rad: float) -> float:
        """Unrounded, unclamped goal [tick] for a joint angle [rad]."""
        return self.model.center_tick + self.cfg.servo_rad(joint_rad) * self.model.ticks_per_rad
