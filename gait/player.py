"""Joint goals of a running gait at any phase, and smooth blends between parameter sets.

The bridge plays the gait the dashboard previews: the feet of :mod:`gaitdeck.gait.trajectory`
(Eq. 4.7 with harmonics), their poses in the hip frames (:func:`gait.world.pelvis_and_foot_poses`)
and the closed-form IK of section 2.2. Time is a phase in cycles, so a change of frequency
changes the phase rate and never jumps. A :class:`Mixture` weights compiled sets (weights sum
to 1): every axis sum and scalar is the weighted sum, so a ramp a = smoothstep(progress)
moves shared terms linearly, fades the others, and keeps goals and speeds continuous.
"""

from __future__ import annotations

import itertools
import os
from dataclasses import dataclass, field

import numpy as np

from ..kinematics.leg_ik import solve_legs_ik
from ..kinematics.profile import RobotProfile
from .params import AXES, GaitParams
from .trajectory import feet_from_sums, term_table
from .world import pelvis_and_foot_poses

#: Scalars of a set that are blended linearly (all SI): the order of ``CompiledGait.scalars``.
SCALARS = ("frequency", "stance_width", "x_offset", "z_ground_offset", "hip_height", "torso_pitch",
           "gyro_hip_roll_gain", "gyro_ankle_roll_gain", "gyro_hip_pitch_gain", "gyro_ankle_pitch_gain")
_F, _W, _XO, _ZO, _H, _P = range(6)
GAIN_SLICE = slice(6, 10)
_KEYS = itertools.count(1)


def stand_params(params: GaitParams) -> GaitParams:
    """The stand pose of a set: every amplitude zero and no ground offset, so both feet rest
    flat at (x_offset, +/- stance_width / 2) under the hips at the set's hip height and lean.
    The stabiliser gains stay (standing is stabilised too)."""
    doc = params.model_dump()
    for axis in AXES:
        doc[axis]["terms"] = [dict(t, amplitude=0.0) for t in doc[axis]["terms"]]
    doc["z_ground_offset"] = 0.0
    return GaitParams.model_validate(doc)


def sway_params(params: GaitParams) -> GaitParams:
    """The set's lateral sway alone, both feet flat: every x, z and yaw amplitude zero and no
    ground offset. Starting from stand, the robot first sways (the COM swings over each foot
    in turn, Eq. 4.6) and only then starts stepping; blending the whole gait in at once lifts
    a foot before the body is over the other one, and the robot falls (in MuJoCo too)."""
    doc = params.model_dump()
    for axis in ("x", "z", "yaw"):
        doc[axis]["terms"] = [dict(t, amplitude=0.0) for t in doc[axis]["terms"]]
    # In y only the common sway: an anti-phase term of odd multiple moves the feet against each
    # other (a side step's steps), which with both feet down is the legs fighting (section 4.3).
    y_legs = doc["y"]["legs"]
    doc["y"]["terms"] = [dict(t, amplitude=0.0) if (t["legs"] or y_legs) == "anti_phase" and t["multiple"] % 2 else t
                         for t in doc["y"]["terms"]]
    doc["z_ground_offset"] = 0.0
    return GaitParams.model_validate(doc)


@dataclass(frozen=True, eq=False)
class CompiledGait:
    """One parameter set as arrays: the term table of :func:`trajectory.term_table` (multiples
    (K,), phases (K,) [rad], weights (K, 8)) and the scalars of :data:`SCALARS`."""

    params: GaitParams
    version: str
    multiple: np.ndarray
    phase: np.ndarray
    weights: np.ndarray
    scalars: np.ndarray
    #: the joint torque the analysis predicts over one cycle, (2, n, 6) [N m] at n phases evenly
    #: spread over [0, 1): the engine's feed-forward. It is held by the gait it belongs to, so a
    #: later gait can never inherit it.
    torque_nm: np.ndarray | None = None
    #: who it is: unique across processes and kept by a pickled copy (the engine may run in a
    #: process of its own, and checks that a set was validated from the gaits it holds)
    key: tuple[int, int] = field(default_factory=lambda: (os.getpid(), next(_KEYS)))

    @classmethod
    def of(cls, params: GaitParams, version: str = "", torque_nm=None) -> "CompiledGait":
        mult, phase, weights = term_table(params)
        scalars = np.array([float(getattr(params, name)) for name in SCALARS])
        table = None if torque_nm is None else np.asarray(torque_nm, dtype=float)
        if table is not None and (table.ndim != 3 or table.shape[0] != 2 or table.shape[2] != 6 or not table.shape[1]):
            raise ValueError(f"torque_nm: need shape (2, n, 6) with n > 0, got {table.shape}")
        return cls(params, version, mult, phase, weights, scalars, table)

    def torque_at(self, phase_cycles: float) -> np.ndarray | None:
        """The predicted torque (2, 6) [N m] at a phase [cycles], or None without a table."""
        table = self.torque_nm
        if table is None:
            return None
        n = table.shape[1]
        return table[:, int((phase_cycles % 1.0) * n) % n]

    def axis_sums(self, phase_cycles: np.ndarray) -> np.ndarray:
        """(8, N) per (axis, leg) sums of sinusoids at the phases [cycles]."""
        if self.multiple.size == 0:
            return np.zeros((8, phase_cycles.shape[0]))
        arg = (2 * np.pi * phase_cycles)[:, None] * self.multiple + self.phase
        return (np.sin(arg) @ self.weights).T


@dataclass(frozen=True, eq=False)
class Mixture:
    """Compiled sets with weights (summing to 1) that the feet follow together."""

    parts: tuple[CompiledGait, ...]
    weights: tuple[float, ...]

    @classmethod
    def single(cls, gait: CompiledGait) -> "Mixture":
        return cls((gait,), (1.0,))

    def blend_to(self, target: CompiledGait, a: float) -> "Mixture":
        """(1 - a) self + a target, with parts of zero weight dropped."""
        a = float(min(1.0, max(0.0, a)))
        parts, weights = [], []
        has_target = False
        for p, w in zip(self.parts, self.weights):
            w = w * (1.0 - a)  # every part scaled, the target's too, before it gains a
            if p is target:
                w += a
                has_target = True
            if w > 0.0:
                parts.append(p)
                weights.append(w)
        if a > 0.0 and not has_target:
            parts.append(target)
            weights.append(a)
        return Mixture(tuple(parts), tuple(weights))

    @property
    def dominant(self) -> CompiledGait:
        return self.parts[int(np.argmax(self.weights))]

    def scalars(self) -> np.ndarray:
        return sum(w * p.scalars for p, w in zip(self.parts, self.weights))

    @property
    def frequency_hz(self) -> float:
        # the frequency alone, same operations in the same order as scalars()[_F] (the engine
        # and Engine.transition_origin need it every tick)
        return float(sum(w * p.scalars[_F] for p, w in zip(self.parts, self.weights)))


def smoothstep(x):
    """3x^2 - 2x^3 on [0, 1] (zero slope at both ends), clipped outside."""
    if isinstance(x, float):  # one weight per tick: plain floats, the same value, 20x quicker
        x = min(1.0, max(0.0, x))
    else:
        x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def feet_in_walk(parts: tuple[CompiledGait, ...], weights: np.ndarray, phase_cycles: np.ndarray):
    """Feet of a blend at N phases: ``weights`` (N, P) per sample and part.

    Returns (position (2, N, 3) [m] with z the lift >= 0, yaw (2, N) [rad], scalars (N, S)).
    """
    phase_cycles = np.atleast_1d(np.asarray(phase_cycles, dtype=float))
    weights = np.atleast_2d(np.asarray(weights, dtype=float))
    s = np.zeros((8, phase_cycles.shape[0]))
    scal = np.zeros((phase_cycles.shape[0], len(SCALARS)))
    for j, part in enumerate(parts):
        w = weights[:, j]
        s += part.axis_sums(phase_cycles) * w
        scal += w[:, None] * part.scalars
    pos, yaw, _ = feet_from_sums(s.reshape(4, 2, -1), scal[:, _XO], scal[:, _W], scal[:, _ZO])
    return pos, yaw, scal


def joint_goals(profile: RobotProfile, hip_y: np.ndarray, parts: tuple[CompiledGait, ...], weights: np.ndarray,
                phase_cycles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles (2, N, 6) [rad] of a blend at N phases, and the joint-limit excess (2, N, 6).

    Hip height and torso pitch may differ between samples (a ramp): each sample's hip-frame
    poses are built with its own, in one call.
    Raises :class:`UnreachablePoseError` if a foot is out of reach.
    """
    pos, yaw, scal = feet_in_walk(parts, weights, phase_cycles)
    n = pos.shape[1]
    _, poses = pelvis_and_foot_poses(np.zeros((n, 3)), pos, yaw, scal[:, _H], scal[:, _P], hip_y)
    return solve_legs_ik(profile, poses, np.asarray(phase_cycles, dtype=float).reshape(-1))


def hip_y_of(profile: RobotProfile) -> np.ndarray:
    """(2,) hip origin y in the pelvis frame for (right, left) [m]."""
    return profile.hip_y_m
