"""Feet trajectories relative to the walking frame, and the contact schedule they imply.

The walking frame W sits on the ground under the pelvis origin (the midpoint between the
hips), x forward, z up, with the pelvis yaw. Each foot's pose in W is (x, y, z, yaw) from
the sums of sinusoids of :mod:`gaitdeck.gait.params` (Eq. 4.7 with harmonics); z is the
lift above the ground, clipped at zero, and a foot is in contact while its lift is within
``CONTACT_TOLERANCE_M`` of the ground.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import AXES, GaitParams

#: Leg order everywhere (Table 2.1 is the same for both legs).
LEGS: tuple[str, str] = ("right", "left")
#: Lateral sign of each foot's rest position (right foot at -stance_width/2).
FOOT_SIDE = np.array([-1.0, 1.0])
#: A foot this close to the ground is on it [m]: a z term at phase +pi or -pi is the same gait,
#: yet sin(+-pi) is +-1.2e-16, not 0; without a tolerance one foot or the other is down at t = 0.
CONTACT_TOLERANCE_M = 1e-9


@dataclass(frozen=True)
class FeetTrajectory:
    """Feet in the walking frame W over sample times.

    time_s: (N,) [s]; position_in_walk: (2, N, 3) [m] (z = lift >= 0); yaw_in_walk: (2, N)
    [rad]; raw_lift: (2, N) the z sum plus ground offset before clipping [m];
    contact: (2, N) bool, True where the foot is on the ground.
    """

    time_s: np.ndarray
    position_in_walk: np.ndarray
    yaw_in_walk: np.ndarray
    raw_lift: np.ndarray
    contact: np.ndarray


def term_table(params: GaitParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All terms of all axes at once: multiples (K,), phases (K,) [rad] and the (K, 8)
    weights mapping sin(2 pi f m t + phi) to (axis, leg) columns x_R, x_L, y_R, y_L, z_R, z_L,
    yaw_R, yaw_L.

    The left foot's weight of an anti-phase term is (-1)^m A: half a cycle later,
    sin(arg + m pi) = (-1)^m sin(arg).
    """
    mult, phase, rows = [], [], []
    for a, axis in enumerate(AXES):
        spec = params.axis(axis)
        for t in spec.terms:
            anti = (t.legs or spec.legs) == "anti_phase"
            w = [0.0] * 8
            w[2 * a] = t.amplitude
            w[2 * a + 1] = -t.amplitude if (anti and t.multiple % 2) else t.amplitude
            mult.append(t.multiple)
            phase.append(t.phase)
            rows.append(w)
    return np.array(mult, dtype=float), np.array(phase, dtype=float), np.array(rows).reshape(-1, 8)


def feet_from_sums(sums: np.ndarray, x_offset, stance_width, z_ground_offset) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Feet in W from the (axis, leg) sums of sinusoids: ``sums`` (4, 2, N) [m, rad]; the
    offsets [m] are one value or (N,), one a sample (a blend between sets).

    Returns (position (2, N, 3) [m] with z the lift clipped at the ground, yaw (2, N) [rad],
    raw lift (2, N) [m] before clipping).
    """
    raw_lift = sums[2] + z_ground_offset
    pos = np.empty((2, sums.shape[2], 3))
    pos[..., 0] = sums[0] + x_offset
    pos[..., 1] = sums[1] + FOOT_SIDE[:, None] * stance_width / 2
    pos[..., 2] = np.where(raw_lift <= CONTACT_TOLERANCE_M, 0.0, raw_lift)  # z clipped at the ground
    return pos, sums[3], raw_lift


def feet_trajectory(params: GaitParams, times_s: np.ndarray) -> FeetTrajectory:
    """Evaluate both feet at ``times_s`` (vectorised over samples)."""
    times_s = np.asarray(times_s, dtype=float)
    mult, phase, weights = term_table(params)
    omega = 2 * np.pi * params.frequency * mult  # (K,) [rad/s]
    s = (np.sin(times_s[:, None] * omega + phase) @ weights).T.reshape(4, 2, -1)  # (axis, leg, N)
    pos, yaw, raw_lift = feet_from_sums(s, params.x_offset, params.stance_width, params.z_ground_offset)
    return FeetTrajectory(times_s, pos, yaw, raw_lift, raw_lift <= CONTACT_TOLERANCE_M)


def samples_per_cycle(period_s: float, sample_rate_hz: float) -> int:
    """Samples in one cycle: the rate times the period, rounded, and never fewer than 8."""
    return max(8, int(round(period_s * sample_rate_hz)))


def cycle_times(params: GaitParams, sample_rate_hz: float, cycles: int = 1) -> tuple[np.ndarray, float]:
    """Sample times covering ``cycles`` whole cycles, and the exact step dt [s]: n samples a
    cycle (:func:`samples_per_cycle`) with dt = period / n, so sampling is exactly periodic."""
    n = samples_per_cycle(params.period_s, sample_rate_hz)
    dt = params.period_s / n
    return np.arange(n * cycles) * dt, dt
