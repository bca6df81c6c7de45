"""The one interface every robot backend implements, and the values that cross it.

The bridge's engine loop (``hardware/engine.py``) computes the joint goals of every tick from
the gait and calls :meth:`Backend.step`; it never knows whether a real Dynamixel bus, the
emulated servo chain or the MuJoCo robot is behind it.

Conventions (as everywhere in gaitdeck): leg order ``LEGS = ("right", "left")``, joint order
``JOINTS`` (Table 2.1: hip_yaw, hip_roll, hip_pitch, knee, ankle_pitch, ankle_roll), joint
angles in rad in the Table 2.1 convention, arrays shaped (2, 6). A backend maps these to its
own actuators (servo IDs, direction, offset, gear ratio, dual servos; MuJoCo joints).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field

import numpy as np

from ...kinematics.errors import GaitdeckError


class BackendError(GaitdeckError):
    """The backend cannot start or go on (device missing, model cannot be built...)."""


@dataclass(frozen=True)
class BackendFault:
    """A fault the backend saw this tick. Any fault makes the bridge do a safe stop.

    code: short machine-readable kind: ``"servo_error"`` (error bits set), ``"no_reply"``
    (a servo did not answer), ``"device_lost"`` (the port vanished), ``"checksum"``,
    ``"fallen"`` is *not* a fault (see :attr:`Measurement.fallen`).
    """

    code: str
    message: str
    servo_id: int | None = None
    joint: str | None = None  # "right.knee" style, when known

    def to_dict(self) -> dict:
        return {"code": self.code, "message": self.message, "servo_id": self.servo_id, "joint": self.joint}


@dataclass(frozen=True)
class JointCommand:
    """What the engine asks for in one tick.

    goal_rad: (2, 6) joint goals [rad], Table 2.1 convention.
    torque_nm: (2, 6) the torque the gait analysis predicts at this instant [N m]; a real bus
        ignores it, the emulated chain uses it as the servos' load (so sensed current follows
        the computed torque), physics ignores it (it computes its own).
    """

    goal_rad: np.ndarray
    torque_nm: np.ndarray | None = None


@dataclass
class Measurement:
    """What the backend measured during one tick. NaN marks a value not read this tick
    (a bus backend spreads its reads over ticks).

    time_s: backend time of the reading [s] (monotonic clock, or simulated time in physics).
    position_rad: (2, 6) measured joint angles [rad], Table 2.1 convention.
    current_a: (2, 6) measured current per joint (sum over its servos) [A].
    gyro_rad_s: (3,) torso angular velocity in the torso frame (x forward, y left, z up)
        [rad/s], or None without an IMU.
    accel_m_s2: (3,) torso specific force in the torso frame [m/s^2], or None.
    torso_quat_wxyz: (4,) torso orientation in the world, or None (physics only).
    torso_position_m: (3,) torso (pelvis) origin in the world [m], or None (physics only).
    cop_m: (2,) centre of pressure on the ground in the world (x, y) [m], or None when not
        measured or no foot is loaded.
    foot_force_n: (2,) vertical ground force on each foot [N], or None.
    fallen: the robot is down (physics: torso tilt or height past a threshold).
    faults: faults seen this tick.
    """

    time_s: float
    position_rad: np.ndarray
    current_a: np.ndarray
    gyro_rad_s: np.ndarray | None = None
    accel_m_s2: np.ndarray | None = None
    torso_quat_wxyz: np.ndarray | None = None
    torso_position_m: np.ndarray | None = None
    cop_m: np.ndarray | None = None
    foot_force_n: np.ndarray | None = None
    fallen: bool = False
    faults: list[BackendFault] = field(default_factory=list)


class Backend(abc.ABC):
    """A robot the engine drives, one tick at a time.

    Life cycle: ``open(stand_rad)`` once -> ``step(cmd, dt_s)`` every tick -> ``close()``.
    ``open`` powers up and holds the stand pose (on a real bus: torque on, goals at the
    stand pose with a slow speed limit; in physics: the robot placed standing on the floor).
    ``close`` never drops a standing robot: a bus backend leaves torque on and the last
    goals held unless ``release=True``.
    """

    #: "dynamixel", "servo-sim" or "physics"
    name: str = ""
    #: True if :meth:`step` advances simulated time by ``dt_s`` (physics): the engine may
    #: then run it faster than real time in tests.
    simulated_time: bool = False

    @abc.abstractmethod
    def open(self, stand_rad: np.ndarray) -> Measurement:
        """Connect and hold ``stand_rad`` (2, 6) [rad]. Raises :class:`BackendError`."""

    @abc.abstractmethod
    def step(self, cmd: JointCommand, dt_s: float) -> Measurement:
        """Send this tick's goals (one sync write on a bus) and return what was measured.

        Must not raise for a servo or link fault: report it in ``Measurement.faults``.
        Physics advances the simulation by ``dt_s`` [s].
        """

    @abc.abstractmethod
    def close(self, release: bool = False) -> None:
        """Disconnect. ``release=True`` turns the servos' torque off (only on request)."""

    def push(self, impulse_n_s: np.ndarray) -> None:
        """Apply an impulse [N s] (world frame) to the torso. Physics only."""
        raise BackendError(f"the {self.name or type(self).__name__} backend cannot be pushed (physics only)")

    def describe(self) -> dict:
        """JSON-ready facts about the backend for the status message (device, baud, model...)."""
        return {"name": self.name}
