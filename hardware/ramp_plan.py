"""The ramp schedule, once: which blend the robot walks at which phase while one set replaces
another, and when each ramp starts and ends.

A ramp blends from a :class:`~gaitdeck.gait.player.Mixture` into one compiled set with the
weight a = smoothstep((phase - start_phase) / length_cycles) (a = 1 for a length of 0); the
phase runs at the blend's frequency, one tick at a time (phase += f(blend at phase) x dt), and
the ramp ends on the first tick whose phase gives a = 1. Three ramps exist (:class:`RampPlan`
makes them from the config):

* a start from stand: the entry sway alone (feet flat) over ``entry_cycles`` from phase 0,
  then the steps over ``ramp_cycles`` anchored where the entry ends; or, without an entry,
  the steps straight in over ``ramp_cycles``;
* an apply while walking: from the blend walked at a cycle boundary over ``ramp_cycles``;
* a stand-down: from the blend walked at a (half-)cycle boundary into a stand pose over
  ``stand_ramp_cycles``.

The engine plays these ramps (:class:`~gaitdeck.hardware.engine.Engine`), its transition
origin plays one forward to find where it ends (:meth:`Ramp.end_tick_phase`), and the
transition check generates their ticks (:meth:`Ramp.ticks`) to judge the goals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..gait.player import CompiledGait, Mixture, smoothstep

#: the default lengths [cycles] of the three ramps (``EngineConfig``'s defaults)
RAMP_CYCLES = 2.0
STAND_RAMP_CYCLES = 0.5
ENTRY_CYCLES = 2.0


@dataclass(frozen=True, eq=False)
class RampTicks:
    """A ramp tick by tick: ``weights`` (N, P) over ``parts`` at ``phases`` (N,) [cycles]."""

    parts: tuple[CompiledGait, ...]
    weights: np.ndarray
    phases: np.ndarray


@dataclass(frozen=True, eq=False)
class Ramp:
    """From ``start`` into ``target``, anchored at ``start_phase`` [cycles], over
    ``length_cycles``. ``kind``: "entry", "apply" or "stand". ``then``: the ramp that follows
    it from its end (an entry's apply ramp), or None."""

    start: Mixture
    target: CompiledGait
    start_phase: float
    length_cycles: float
    kind: str
    then: "Ramp | None" = None

    def weight(self, phase: float) -> float:
        """The target's weight at ``phase`` [cycles]: smoothstep of the progress."""
        if self.length_cycles <= 0:
            return 1.0
        return float(smoothstep((phase - self.start_phase) / self.length_cycles))

    def describe(self, phase: float) -> dict:
        """What the status and the telemetry say of it at ``phase``: kind, target, progress."""
        return {"kind": self.kind, "version": self.target.version, "progress": self.weight(phase)}

    def mix_at(self, phase: float) -> Mixture:
        """The blend walked at ``phase``."""
        return self.start.blend_to(self.target, self.weight(phase))

    @cached_property
    def _frequencies_hz(self) -> tuple[float, float]:
        return self.start.frequency_hz, Mixture.single(self.target).frequency_hz

    def _frequency_of_weight(self, a: float) -> float:
        f_start, f_target = self._frequencies_hz
        return (1.0 - a) * f_start + a * f_target

    def frequency_hz(self, phase: float) -> float:
        """The blend's frequency at ``phase`` [Hz]: (1 - a) f(start) + a f(target)."""
        return self._frequency_of_weight(self.weight(phase))

    def next_phase(self, phase: float, dt_s: float) -> float:
        """The phase one tick of ``dt_s`` [s] later: the blend's frequency at ``phase``."""
        return phase + self.frequency_hz(phase) * dt_s

    @property
    def last(self) -> "Ramp":
        """The last ramp of this one and those that follow it."""
        ramp = self
        while ramp.then is not None:
            ramp = ramp.then
        return ramp

    def end_tick_phase(self, phase: float, dt_s: float) -> float:
        """The phase of the tick that ends this ramp and those that follow it, played tick by
        tick of ``dt_s`` [s] from ``phase`` (a tick ending one ramp is played in the blend of
        the next from the tick after it)."""
        ramp = self
        while ramp is not None:
            phase = ramp.next_phase(phase, dt_s)
            if ramp.weight(phase) >= 1.0:
                ramp = ramp.then
        return phase

    def ticks(self, rate_hz: float, first_phase: float | None = None) -> RampTicks:
        """This ramp (alone, not ``then``) tick by tick at ``rate_hz`` from ``first_phase``
        (default the anchor) up to the tick that ends it: the engine's phase sequence. Parts
        are ``start.parts`` and then ``target`` (if not among them)."""
        first = self.start_phase if first_phase is None else first_phase
        for name, v in (("start_phase", self.start_phase), ("cycles", self.length_cycles), ("rate_hz", rate_hz),
                        ("first_phase", first)):
            if not math.isfinite(v):  # a NaN phase never reaches weight 1: the loop would not end
                raise ValueError(f"{name} is {v!r}: a ramp needs finite phases, length and rate")
        if rate_hz <= 0:
            raise ValueError(f"rate_hz is {rate_hz!r}: it must be > 0")
        dt = 1.0 / rate_hz
        start, target = self.start, self.target
        parts = start.parts + ((target,) if target not in start.parts else ())
        w0 = np.array([dict(zip(start.parts, start.weights)).get(p, 0.0) for p in parts])
        wt = np.array([1.0 if p is target else 0.0 for p in parts])
        phases, progress = [], []
        phase = first
        while True:  # a few hundred scalar steps
            a = self.weight(phase)
            phases.append(phase)
            progress.append(a)
            if a >= 1.0:
                break
            phase += self._frequency_of_weight(a) * dt  # next_phase, the weight known
        a = np.array(progress)[:, None]
        return RampTicks(parts, (1 - a) * w0 + a * wt, np.array(phases))


@dataclass(frozen=True)
class RampPlan:
    """The lengths [cycles] of the ramps, and the ramps they make (see the module doc)."""

    ramp_cycles: float = RAMP_CYCLES
    stand_ramp_cycles: float = STAND_RAMP_CYCLES
    entry_cycles: float = ENTRY_CYCLES

    @classmethod
    def of(cls, config) -> "RampPlan":
        """The plan of a config with the three lengths (an ``EngineConfig``)."""
        return cls(config.ramp_cycles, config.stand_ramp_cycles, config.entry_cycles)

    def start(self, stand: CompiledGait, sway: CompiledGait, gait: CompiledGait) -> Ramp:
        """A start from ``stand`` at phase 0: the sway over ``entry_cycles`` then ``gait``
        over ``ramp_cycles`` anchored at the entry's end; without an entry, ``gait`` at once."""
        held = Mixture.single(stand)
        if self.entry_cycles > 0:
            steps = Ramp(Mixture.single(sway), gait, self.entry_cycles, self.ramp_cycles, "apply")
            return Ramp(held, sway, 0.0, self.entry_cycles, "entry", steps)
        return self.apply(held, gait, 0.0)

    def apply(self, walked: Mixture, gait: CompiledGait, at_phase: float) -> Ramp:
        """From the blend ``walked`` at the cycle boundary ``at_phase`` into ``gait``."""
        return Ramp(walked, gait, at_phase, self.ramp_cycles, "apply")

    def stand_down(self, walked: Mixture, stand: CompiledGait, at_phase: float) -> Ramp:
        """From the blend ``walked`` at the boundary ``at_phase`` into the stand pose ``stand``."""
        return Ramp(walked, stand, at_phase, self.stand_ramp_cycles, "stand")


__all__ = ["RAMP_CYCLES", "STAND_RAMP_CYCLES", "ENTRY_CYCLES", "Ramp", "RampPlan", "RampTicks"]
