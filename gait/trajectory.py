"""Feet trajectories relative to the walking frame, and the contact schedule they imply.

The walking frame W sits on the ground under the pelvis origin (the midpoint between the
hips), x forward, z up, with the pelvis yaw. Each foot's pose in W is (x, y, z, yaw) from
the sums of sinusoids of :mod:`gaitdeck.gait.params` (Eq. 4.7 with harmonics); z is the
lift above the ground, clipped at zero, and a foot is in contact while it is clipped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import AXES, GaitParams

#: Leg order everywhere (Table 2.1 is the same for both legs).
LEGS: tuple[str, str] = ("right", "left")
#: Lateral sign of each foot's rest position (right foot at -stance_width/2).
FOOT_SIDE = np.array([-1.0, 1.0])


def axis_terms(params: GaitParams, axis: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, m, phi, left_shift) arrays of an axis's terms; left_shift is the left foot's
    extra phase [rad]: m pi for an anti-phase term (half a cycle later), 0 in phase."""
    spec = params.axis(axis)
    terms = spec.terms
    mult = np.array([t.multiple for t in terms], dtype=float)
    anti = np.array([(t.legs or spec.legs) == "anti_phase" for t in terms], dtype=bool)
    return (
        np.array([t.amplitude for t in terms], dtype=float),
        mult,
        np.array([t.phase for t in terms], dtype=float),
        np.where(anti, np.pi * mult, 0.0),
    )


def axis_sum(params: GaitParams, axis: str, times_s: np.ndarray) -> np.ndarray:
    """(2, N) s_a(t) for the right and the left foot (before offsets and clipping)."""
    amp, mult, phase, left_shift = axis_terms(params, axis)
    out = np.zeros((2, times_s.shape[0]))
    if amp.size == 0:
        return out
    omega = 2 * np.pi * params.frequency * mult  # (K,)
    arg = omega[None, :] * times_s[:, None] + phase[None, :]  # (N, K)
    sin_arg = np.sin(arg)
    out[0] = sin_arg @ amp
    # half a cycle later for anti-phase terms: a term of multiple m shifts its phase by m pi,
    # i.e. sin(arg + m pi) = (-1)^m sin(arg)
    out[1] = sin_arg @ (amp * np.cos(left_shift)) if left_shift.any() else out[0]
    return out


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


def _term_table(params: GaitParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All terms of all axes at once: angular frequencies (K,) [rad/s], phases (K,) [rad]
    and the (K, 8) weights mapping sin(w t + phi) to (axis, leg) columns x_R, x_L, y_R, ...

    The left foot's weight of an anti-phase term is (-1)^m A: half a cycle later,
    sin(arg + m pi) = (-1)^m sin(arg).
    """
    omega, phase, rows = [], [], []
    two_pi_f = 2 * np.pi * params.frequency
    for a, axis in enumerate(AXES):
        spec = params.axis(axis)
        for t in spec.terms:
            omega.append(two_pi_f * t.multiple)
            phase.append(t.phase)
            anti = (t.legs or spec.legs) == "anti_phase"
            w = [0.0] * 8
            w[2 * a] = t.amplitude
            w[2 * a + 1] = -t.amplitude if (anti and t.multiple % 2) else t.amplitude
            rows.append(w)
    return np.array(omega), np.array(phase), np.array(rows).reshape(-1, 8)


def feet_trajectory(params: GaitParams, times_s: np.ndarray) -> FeetTrajectory:
    """Evaluate both feet at ``times_s`` (vectorised over samples)."""
    times_s = np.asarray(times_s, dtype=float)
    omega, phase, weights = _term_table(params)
    s = (np.sin(times_s[:, None] * omega + phase) @ weights).T.reshape(4, 2, -1)  # (axis, leg, N)
    raw_lift = s[2] + params.z_ground_offset
    pos = np.empty((2, times_s.shape[0], 3))
    pos[..., 0] = s[0] + params.x_offset
    pos[..., 1] = s[1] + (FOOT_SIDE * params.stance_width / 2)[:, None]
    pos[..., 2] = np.maximum(raw_lift, 0.0)  # z clipped at the ground
    return FeetTrajectory(times_s, pos, s[3], raw_lift, raw_lift <= 0.0)


def cycle_times(params: GaitParams, sample_rate_hz: float, cycles: int = 1) -> tuple[np.ndarray, float]:
    """Sample times covering ``cycles`` whole cycles, and the exact step dt [s].

    The number of samples per cycle is the rate times the period, rounded, so the cycle is
    sampled exactly periodically (dt = period / n).
    """
    n = max(8, int(round(params.period_s * sample_rate_hz)))
    dt = params.period_s / n
    return np.arange(n * cycles) * dt, dt
