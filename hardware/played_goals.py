"""The joint goals the engine plays for a set started from stand, all ticks at once.

A rollout in physics (``hardware/physics_rollout.py``) has to drive the robot exactly as the
bridge would: the stand pose, the entry sway over ``entry_cycles``, the steps ramped in over
``ramp_cycles`` (``hardware/ramp_plan.py``), then the set itself, every goal moved at most
``max speed x dt`` from the last one and clipped to the joint limits (``Engine.tick``). This
module builds that sequence vectorised over the ticks, from the same ramps (``Ramp.ticks``)
and the same IK call (``gait.player.joint_goals``); ``tests/hardware/test_played_goals.py``
checks it tick for tick against the :class:`~gaitdeck.hardware.engine.Engine` itself.

The stabiliser of section 4.4 (gyro gains) needs the measured rate every tick, so it is not
part of an open-loop sequence: :attr:`PlayedGoals.stabilised` says whether a rollout must
close that loop tick by tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..gait.player import GAIN_SLICE, CompiledGait, hip_y_of, joint_goals
from ..kinematics.profile import RobotProfile
from .ramp_plan import RampPlan
from .staged_set import StagedSet


@dataclass(frozen=True, eq=False)
class PlayedGoals:
    """The engine's ticks from the start command on: tick 0 is the stand pose held at open.

    phase_cycles (T,): the gait phase of each tick [cycles]. weights (T, 3): the blend of
    (stand, sway, gait) each tick walks. desired_rad (T, 2, 6): the blend's IK [rad].
    goal_rad (T, 2, 6): what the engine sends, after the speed clamp and the joint limits.
    steady_from: the first tick that walks the set alone (its ramps over). rate_hz: the tick
    rate. stabilised: the set has gyro gains, so the stabiliser's offsets are to be added in
    closed loop (see the module doc). rate_limited_ticks: ticks whose goal the speed clamp cut
    (the engine's counter of the same name).
    """

    phase_cycles: np.ndarray
    weights: np.ndarray
    desired_rad: np.ndarray
    goal_rad: np.ndarray
    steady_from: int
    rate_hz: float
    stabilised: bool
    rate_limited_ticks: int
    #: (T, 4) the stabiliser's gains each tick walks (the blend's: section 4.4) [s]
    gains: np.ndarray
    #: ``EngineConfig.speed_limit_fraction`` the goals were clamped with
    speed_limit_fraction: float = 1.0

    @property
    def time_s(self) -> np.ndarray:
        """(T,) each tick's time from the start command [s] (tick 0 at 0)."""
        return np.arange(self.goal_rad.shape[0]) / self.rate_hz


def ramp_phases(plan: RampPlan, staged: StagedSet, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """The phases (N,) [cycles] and (stand, sway, gait) weights (N, 3) of the start's ramps,
    tick by tick from the anchor (tick 0) to the tick that ends the last one."""
    parts = (staged.stand, staged.sway, staged.gait)
    phases, weights = [], []
    ramp = plan.start(staged.stand, staged.sway, staged.gait)
    first = None
    while ramp is not None:
        ticks = ramp.ticks(rate_hz, first)
        keep = slice(0, None) if first is None else slice(1, None)  # the tick ending a ramp is played once
        w = np.zeros((ticks.phases.shape[0], 3))
        for j, part in enumerate(ticks.parts):
            w[:, _index_of(parts, part)] += ticks.weights[:, j]
        phases.append(ticks.phases[keep])
        weights.append(w[keep])
        first = float(ticks.phases[-1])
        ramp = ramp.then
    return np.concatenate(phases), np.concatenate(weights)


def _index_of(parts: tuple[CompiledGait, ...], part: CompiledGait) -> int:
    for i, p in enumerate(parts):
        if p is part:
            return i
    raise ValueError(f"a ramp walks {part.version!r}, which is not the set, its sway or its stand pose")


def played_goals(profile: RobotProfile, staged: StagedSet, plan: RampPlan, rate_hz: float, duration_s: float,
                 speed_limit_fraction: float = 1.0, after_ramps: bool = False) -> PlayedGoals:
    """The engine's goals for ``staged`` started from its stand pose, for ``duration_s`` [s]
    at ``rate_hz`` (the ramps of ``plan``; ``speed_limit_fraction`` as in ``EngineConfig``);
    with ``after_ramps`` the duration counts from the tick that ends the ramps.

    Raises :class:`~gaitdeck.kinematics.errors.UnreachablePoseError` where the engine would
    fault on a foot out of reach.
    """
    if not (math.isfinite(duration_s) and duration_s > 0 and math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"duration_s and rate_hz must be finite and > 0, got {duration_s!r} and {rate_hz!r}")
    dt = 1.0 / rate_hz
    phases, weights = ramp_phases(plan, staged, rate_hz)
    n_ticks = int(round(duration_s * rate_hz)) + (phases.shape[0] if after_ramps else 1)
    steady_from = phases.shape[0]
    if steady_from < n_ticks:  # the set alone: phase += f dt each tick, the engine's sequential sum
        f = staged.gait.scalars[0] * 1.0  # Mixture.frequency_hz of the set alone, same operations
        rest = np.cumsum(np.concatenate([[phases[-1]], np.full(n_ticks - steady_from, f * dt)]))[1:]
        phases = np.concatenate([phases, rest])
        weights = np.concatenate([weights, np.tile([0.0, 0.0, 1.0], (n_ticks - steady_from, 1))])
    phases, weights = phases[:n_ticks], weights[:n_ticks]
    desired, _ = joint_goals(profile, hip_y_of(profile), (staged.stand, staged.sway, staged.gait), weights, phases)
    desired = np.moveaxis(desired, 1, 0)  # (T, 2, 6)
    desired[0] = _stand_goal(profile, staged.stand)  # the pose held at open (the entry's anchor)
    goal, limited = clamp_goals(profile, desired, dt, speed_limit_fraction)
    gains = weights @ np.stack([p.scalars[GAIN_SLICE] for p in (staged.stand, staged.sway, staged.gait)])
    return PlayedGoals(phases, weights, desired, goal, min(steady_from, n_ticks), float(rate_hz),
                       bool(np.any(gains)), limited, gains, float(speed_limit_fraction))


def _stand_goal(profile: RobotProfile, stand: CompiledGait) -> np.ndarray:
    q, _ = joint_goals(profile, hip_y_of(profile), (stand,), np.ones((1, 1)), np.zeros(1))  # Engine._stand_goal
    return q[:, 0]


def clamp_goals(profile: RobotProfile, desired_rad: np.ndarray, dt_s: float,
                speed_limit_fraction: float = 1.0) -> tuple[np.ndarray, int]:
    """``Engine.tick``'s safety on a whole sequence (T, 2, 6) [rad]: each goal at most
    ``v_max dt`` from the last (the first is taken as it is: the pose held at open) and inside
    the joint limits. Returns the goals and how many ticks the speed clamp cut."""
    vmax_dt = np.broadcast_to(profile.max_joint_speed_rad_s * speed_limit_fraction, (2, 6)) * dt_s
    lo, hi = np.broadcast_to(profile.joint_min_rad, (2, 6)), np.broadcast_to(profile.joint_max_rad, (2, 6))
    step = np.diff(desired_rad, axis=0)
    inside = (desired_rad >= lo).all() and (desired_rad <= hi).all()
    if inside and not (np.abs(step) > vmax_dt + 1e-12).any():
        return desired_rad.copy(), 0  # no tick is cut: the clamp is the identity, goal = desired
    goal = np.empty_like(desired_rad)
    goal[0] = np.clip(desired_rad[0], lo, hi)
    limited = 0
    for k in range(1, desired_rad.shape[0]):  # each tick depends on the last goal: sequential
        want = desired_rad[k] - goal[k - 1]
        if np.any(np.abs(want) > vmax_dt + 1e-12):
            limited += 1
        goal[k] = np.clip(goal[k - 1] + np.clip(want, -vmax_dt, vmax_dt), lo, hi)
    return goal, limited


__all__ = ["PlayedGoals", "played_goals", "clamp_goals", "ramp_phases"]
