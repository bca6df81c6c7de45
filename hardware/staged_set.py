"""A validated set ready to walk, and the origin it was validated against.

What a pushed set must be checked against is :meth:`Engine.transition_origin
<gaitdeck.hardware.engine.Engine.transition_origin>`: the blend at the cycle boundary where
its ramp would start (after any ramp under way), and the stand pose a start would begin from.
A set validated against an origin carries it, and the engine refuses to stage it if its
motion has changed since (another set started ramping in, the robot started walking) rather
than play a ramp nobody checked.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..gait.params import GaitParams
from ..gait.player import CompiledGait, Mixture, stand_params, sway_params


@dataclass(frozen=True)
class TransitionOrigin:
    """Where the ramp into a set staged now would start: what the transition check validates.

    ``walking``: the blend the robot walks at ``phase`` [cycles], the first cycle boundary at
    which a staged set would start its ramp (a staged set waits for any ramp under way to end);
    it is always one set (Mixture.single). None if the set can only apply on start (standing,
    stopping). ``stand``: the stand pose a start would begin from: the one held now, or, while
    walking, the one a stop before that boundary returns to (the set then applies on start).
    """

    walking: Mixture | None
    phase: float
    stand: CompiledGait

    def covers(self, now: "TransitionOrigin") -> bool:
        """True if every start ``now`` allows was one of this origin's (gaits by their ``key``:
        an origin may have crossed a process boundary as a copy)."""
        walk_ok = now.walking is None or (self.walking is not None and
                                          [p.key for p in now.walking.parts] == [p.key for p in self.walking.parts])
        return walk_ok and now.stand.key == self.stand.key

    def describe(self) -> str:
        if self.walking is None:
            return f"standing in {self.stand.version}"
        return f"walking {'+'.join(p.version for p in self.walking.parts)}"


@dataclass
class StagedSet:
    """A validated set ready to walk: the compiled gait, its stand pose and its entry sway
    (:func:`gait.player.sway_params`, played first when starting from stand), each with the
    torque the analysis predicts over its cycle (``CompiledGait.torque_nm``), and the origin
    it was validated against (None: not checked against the engine's state)."""

    gait: CompiledGait
    stand: CompiledGait
    sway: CompiledGait | None = None
    origin: TransitionOrigin | None = None

    def __post_init__(self):
        if self.sway is None:
            self.sway = CompiledGait.of(sway_params(self.gait.params), f"sway:{self.gait.version}")

    @classmethod
    def of(cls, params: GaitParams, version: str, torque_nm=None, stand_torque_nm=None, sway_torque_nm=None,
           origin: TransitionOrigin | None = None) -> "StagedSet":
        return cls(CompiledGait.of(params, version, torque_nm),
                   CompiledGait.of(stand_params(params), f"stand:{version}", stand_torque_nm),
                   CompiledGait.of(sway_params(params), f"sway:{version}", sway_torque_nm), origin)

    @property
    def torque_nm(self) -> np.ndarray | None:
        return self.gait.torque_nm

    @property
    def stand_torque_nm(self) -> np.ndarray | None:
        return self.stand.torque_nm

    @property
    def sway_torque_nm(self) -> np.ndarray | None:
        return self.sway.torque_nm


__all__ = ["StagedSet", "TransitionOrigin"]
