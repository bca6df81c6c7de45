"""Actuator model: what each joint's servos can do, and what the gait costs them.

Section 6.2: hip roll, hip pitch and knee are driven by two synchronized EX-106+ through
1:3 gears, the other joints by one servo directly; the joint torque is servos x servo
torque x ratio. A servo is modelled as a DC motor at the supply voltage: it can give
tau_stall (1 - |w_servo| / w_no_load) (the linear torque-speed line), and draws
standby + |tau_servo| / k_t, with k_t = stall torque / stall current (datasheet). Power is
supply voltage x current and energy its integral, laid out like Table 7.1.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .profile import JOINTS, RobotProfile


def available_torque(profile: RobotProfile, speed_rad_s: np.ndarray) -> np.ndarray:
    """(..., 6) torque the joint can give at that joint speed [N m] (torque-speed line)."""
    tmax = profile.max_joint_torque_nm
    wmax = profile.max_joint_speed_rad_s
    return tmax * np.clip(1.0 - np.abs(speed_rad_s) / wmax, 0.0, 1.0)


def joint_stiffness_nm_per_rad(profile: RobotProfile, compliance_slope_ticks: float) -> np.ndarray:
    """(6,) each joint's position stiffness [N m/rad]: a Dynamixel's P law gives full stall
    torque at ``compliance_slope_ticks`` x resolution of error (control table 28-29); n servos
    in parallel through a 1:r gear see the joint error r times and sum their torques r times:
    k_joint = n r^2 tau_stall / (slope x resolution)."""
    if not compliance_slope_ticks > 0:
        raise ValueError(f"compliance_slope_ticks: {compliance_slope_ticks!r} must be > 0")
    n = np.array([a.servos for a in profile.actuators], dtype=float)
    r = np.array([a.gear_ratio for a in profile.actuators])
    stall = np.array([a.servo.stall_torque_nm for a in profile.actuators])
    resolution = np.array([a.servo.resolution_rad for a in profile.actuators])
    return n * r**2 * stall / (compliance_slope_ticks * resolution)


def joint_current(profile: RobotProfile, torque_nm: np.ndarray) -> np.ndarray:
    """(..., 6) current drawn by all servos of each joint [A]."""
    n = np.array([a.servos for a in profile.actuators], dtype=float)
    ratio = np.array([a.gear_ratio for a in profile.actuators])
    kt = np.array([a.servo.torque_constant_nm_per_a for a in profile.actuators])
    standby = np.array([a.servo.standby_current_a for a in profile.actuators])
    # each servo gives tau / (n ratio) and draws standby + that / k_t
    return n * standby + np.abs(torque_nm) / (ratio * kt)


@dataclass(frozen=True)
class EnergyRow:
    joint: str
    current_a: float
    power_w: float
    energy_j: float


@dataclass(frozen=True)
class EnergyTable:
    """Table 7.1 layout: average current, power and energy per joint of one leg.

    ``mean_current_a`` (2, 6) keeps the legs apart; ``rows`` average them like the table's
    "one leg". ``window_s`` is the time the energy is integrated over (Table 7.1 uses 9 s);
    the averages are over the analysed cycle.
    """

    window_s: float
    supply_voltage_v: float
    mean_current_a: np.ndarray  # (2, 6) [A]
    torque_nm: np.ndarray = field(repr=False)  # (2, N, 6), kept for the mechanical power
    speed_rad_s: np.ndarray = field(repr=False)

    @cached_property
    def mechanical_power_w(self) -> float:
        """Both legs, mean over the cycle of sum |tau . omega| [W]."""
        return float(np.abs(self.torque_nm * self.speed_rad_s).sum(axis=(0, 2)).mean())

    @cached_property
    def rows(self) -> tuple[EnergyRow, ...]:
        one_leg = self.mean_current_a.mean(axis=0)
        v, w = self.supply_voltage_v, self.window_s
        return tuple(EnergyRow(j, float(one_leg[k]), float(v * one_leg[k]), float(v * one_leg[k] * w))
                     for k, j in enumerate(JOINTS))

    @cached_property
    def total_current_a(self) -> float:
        return float(self.mean_current_a.mean(axis=0).sum())

    @cached_property
    def total_power_w(self) -> float:
        return self.supply_voltage_v * self.total_current_a

    @cached_property
    def total_energy_j(self) -> float:
        return self.total_power_w * self.window_s

    @cached_property
    def per_leg(self) -> dict:
        v, w = self.supply_voltage_v, self.window_s
        return {
            leg: [{"joint": j, "current_a": float(self.mean_current_a[li, k]), "power_w": float(v * self.mean_current_a[li, k]),
                   "energy_j": float(v * self.mean_current_a[li, k] * w)} for k, j in enumerate(JOINTS)]
            for li, leg in enumerate(("right", "left"))
        }

    def to_dict(self) -> dict:
        return {
            "window_s": self.window_s,
            "supply_voltage_v": self.supply_voltage_v,
            "rows": [r.__dict__ for r in self.rows],
            "per_leg": self.per_leg,
            "total": {"current_a": self.total_current_a, "power_w": self.total_power_w, "energy_j": self.total_energy_j},
            "mechanical_power_w": self.mechanical_power_w,
        }


def energy_table(profile: RobotProfile, current_a: np.ndarray, torque_nm: np.ndarray, speed_rad_s: np.ndarray,
                 window_s: float) -> EnergyTable:
    """Build the Table 7.1 layout from (2, N, 6) currents, torques and speeds over one cycle."""
    return EnergyTable(window_s, profile.supply_voltage_v, current_a.mean(axis=1), torque_nm, speed_rad_s)
