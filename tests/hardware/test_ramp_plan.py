"""hardware/ramp_plan.py against schedules computed by hand (plain floats, the smoothstep
written out), not against the engine or the transition check that read it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaitdeck.gait.player import CompiledGait, Mixture
from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware.engine import EngineConfig
from gaitdeck.hardware.ramp_plan import Ramp, RampPlan


def gait(name: str, frequency_hz: float) -> CompiledGait:
    return CompiledGait.of(get_preset(name).model_copy(update={"frequency": frequency_hz}), f"{name}@{frequency_hz:g}")


def s(x: float) -> float:
    x = min(1.0, max(0.0, x))
    return 3 * x * x - 2 * x * x * x


def test_the_weight_is_the_smoothstep_of_the_progress_from_the_anchor():
    a, b = gait("march_in_place", 1.0), gait("forward_walk", 1.0)
    ramp = Ramp(Mixture.single(a), b, 1.0, 2.0, "apply")
    # progress 0, 1/4, 1/2, 3/4, 1 over two cycles from phase 1: 3x^2 - 2x^3 by hand
    for phase, w in [(0.5, 0.0), (1.0, 0.0), (1.5, 0.15625), (2.0, 0.5), (2.5, 0.84375), (3.0, 1.0), (9.0, 1.0)]:
        assert ramp.weight(phase) == pytest.approx(w, abs=1e-15)
    assert Ramp(Mixture.single(a), b, 1.0, 0.0, "apply").weight(0.0) == 1.0  # no length: at once


def test_the_blend_at_a_phase_weighs_start_and_target():
    a, b, c = gait("march_in_place", 1.0), gait("forward_walk", 1.0), gait("turn_left", 1.0)
    ramp = Ramp(Mixture((a, b), (0.25, 0.75)), c, 0.0, 1.0, "apply")
    mix = ramp.mix_at(0.5)  # weight 1/2: every start part halved, the target at 1/2
    assert mix.parts == (a, b, c)
    assert mix.weights == pytest.approx((0.125, 0.375, 0.5))
    assert ramp.mix_at(0.0).parts == (a, b) and ramp.mix_at(1.0).parts == (c,)


def test_ticks_of_equal_frequencies_step_evenly_to_the_end():
    """1 Hz both, 4 Hz ticks, one cycle: phases 0, 1/4, 1/2, 3/4, 1 (exact in binary) and
    the weights 3x^2 - 2x^3 there; the ramp ends on the tick that reaches weight 1."""
    a, b = gait("march_in_place", 1.0), gait("forward_walk", 1.0)
    ticks = Ramp(Mixture.single(a), b, 0.0, 1.0, "apply").ticks(4.0)
    assert ticks.parts == (a, b)
    np.testing.assert_array_equal(ticks.phases, [0.0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(ticks.weights[:, 1], [0.0, 0.15625, 0.5, 0.84375, 1.0], atol=1e-15)
    np.testing.assert_allclose(ticks.weights.sum(axis=1), 1.0)


def test_ticks_run_at_the_blended_frequency():
    """Start 0.5 Hz, target 1.25 Hz, from phase 2 over 1.5 cycles at 20 Hz: each tick advances
    the phase by ((1 - a) 0.5 + a 1.25) / 20 with a the weight at the tick's phase."""
    a, b = gait("march_in_place", 0.5), gait("forward_walk", 1.25)
    ticks = Ramp(Mixture.single(a), b, 2.0, 1.5, "apply").ticks(20.0)
    phase, expected, weights = 2.0, [], []
    while True:
        w = s((phase - 2.0) / 1.5)
        expected.append(phase)
        weights.append(w)
        if w >= 1.0:
            break
        phase += ((1 - w) * 0.5 + w * 1.25) / 20.0
    np.testing.assert_allclose(ticks.phases, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ticks.weights[:, 1], weights, atol=1e-12)
    assert len(expected) > 30 and ticks.weights[-2, 1] < 1.0


def test_ticks_from_a_later_first_phase_keep_the_anchor():
    """A stand-down anchored at a boundary b is played from the tick after it: the weights
    count from b, the phases from the first phase given."""
    a, b = gait("march_in_place", 1.0), gait("forward_walk", 1.0)
    ticks = Ramp(Mixture.single(a), b, 1.0, 1.0, "stand").ticks(4.0, first_phase=1.25)
    np.testing.assert_array_equal(ticks.phases, [1.25, 1.5, 1.75, 2.0])
    np.testing.assert_allclose(ticks.weights[:, 1], [0.15625, 0.5, 0.84375, 1.0], atol=1e-15)


@pytest.mark.parametrize("bad", [{"start": math.nan}, {"first": math.nan}, {"rate": 0.0}, {"rate": math.inf}])
def test_ticks_refuse_what_would_never_end(bad):
    a, b = gait("march_in_place", 1.0), gait("forward_walk", 1.0)
    ramp = Ramp(Mixture.single(a), b, bad.get("start", 0.0), 1.0, "apply")
    with pytest.raises(ValueError):
        ramp.ticks(bad.get("rate", 100.0), first_phase=bad.get("first"))


def test_a_start_is_the_entry_sway_then_the_steps_anchored_at_its_end():
    stand, sway, walk = gait("march_in_place", 1.0), gait("turn_left", 1.0), gait("forward_walk", 1.0)
    ramp = RampPlan(ramp_cycles=2.0, stand_ramp_cycles=0.5, entry_cycles=1.5).start(stand, sway, walk)
    assert (ramp.kind, ramp.start.parts, ramp.target, ramp.start_phase, ramp.length_cycles) == \
        ("entry", (stand,), sway, 0.0, 1.5)
    steps = ramp.then
    assert (steps.kind, steps.start.parts, steps.target, steps.start_phase, steps.length_cycles) == \
        ("apply", (sway,), walk, 1.5, 2.0)
    assert steps.then is None and ramp.last is steps


def test_a_start_without_an_entry_blends_the_steps_straight_in():
    stand, sway, walk = gait("march_in_place", 1.0), gait("turn_left", 1.0), gait("forward_walk", 1.0)
    ramp = RampPlan(ramp_cycles=1.0, entry_cycles=0.0).start(stand, sway, walk)
    assert (ramp.kind, ramp.start.parts, ramp.target, ramp.start_phase, ramp.length_cycles, ramp.then) == \
        ("apply", (stand,), walk, 0.0, 1.0, None)


def test_apply_and_stand_down_take_their_lengths():
    a, b = gait("march_in_place", 1.0), gait("forward_walk", 1.0)
    plan = RampPlan(ramp_cycles=3.0, stand_ramp_cycles=0.25, entry_cycles=1.0)
    walked = Mixture.single(a)
    apply, down = plan.apply(walked, b, 4.0), plan.stand_down(walked, b, 4.5)
    assert (apply.kind, apply.start_phase, apply.length_cycles) == ("apply", 4.0, 3.0)
    assert (down.kind, down.start_phase, down.length_cycles) == ("stand", 4.5, 0.25)


def test_the_end_of_an_entry_and_its_steps_by_hand():
    """Equal frequencies, 1 Hz at 4 Hz ticks: the entry over 1 cycle ends on the tick at
    phase 1, the steps over 1 cycle anchored at 1 end on the tick at 2."""
    stand, sway, walk = gait("march_in_place", 1.0), gait("turn_left", 1.0), gait("forward_walk", 1.0)
    ramp = RampPlan(ramp_cycles=1.0, entry_cycles=1.0).start(stand, sway, walk)
    assert ramp.end_tick_phase(0.0, 0.25) == 2.0
    assert ramp.then.end_tick_phase(1.25, 0.25) == 2.0
    assert ramp.end_tick_phase(0.5, 0.25) == 2.0  # from mid-entry


def test_the_end_at_differing_frequencies_by_hand():
    """A 0.5 Hz entry sway into 1.25 Hz steps: the tick ending the entry is played at the
    sway's blend; the steps from the next tick on, anchored at the entry's end."""
    stand, sway, walk = gait("march_in_place", 0.5), gait("turn_left", 0.5), gait("forward_walk", 1.25)
    ramp = RampPlan(ramp_cycles=1.0, entry_cycles=1.0).start(stand, sway, walk)
    dt, phase = 0.01, 0.0
    while s(phase) < 1.0:  # the entry: 0.5 Hz whatever the weight
        phase += 0.5 * dt
    while True:  # the steps
        w = s(phase - 1.0)
        phase += ((1 - w) * 0.5 + w * 1.25) * dt
        if s(phase - 1.0) >= 1.0:
            break
    assert ramp.end_tick_phase(0.0, dt) == pytest.approx(phase, abs=1e-12)


def test_the_plan_of_a_config_and_the_defaults_agree():
    assert RampPlan.of(EngineConfig()) == RampPlan()
    assert RampPlan() == RampPlan(ramp_cycles=2.0, stand_ramp_cycles=0.5, entry_cycles=2.0)
    assert RampPlan.of(EngineConfig(ramp_cycles=3.0, stand_ramp_cycles=1.0, entry_cycles=0.0)) == \
        RampPlan(3.0, 1.0, 0.0)


def test_the_frequency_is_the_weighted_one_of_start_and_target():
    """Start 1/4 at 0.5 Hz + 3/4 at 1 Hz (0.875 Hz), target 2 Hz: at weight 1/2, 1.4375 Hz;
    the blend the feet follow there has that frequency too."""
    a, b, c = gait("march_in_place", 0.5), gait("forward_walk", 1.0), gait("turn_left", 2.0)
    ramp = Ramp(Mixture((a, b), (0.25, 0.75)), c, 0.0, 1.0, "apply")
    assert ramp.frequency_hz(0.0) == pytest.approx(0.875) and ramp.frequency_hz(1.0) == pytest.approx(2.0)
    assert ramp.frequency_hz(0.5) == pytest.approx(1.4375)
    assert ramp.mix_at(0.5).frequency_hz == pytest.approx(1.4375)
    assert ramp.next_phase(0.5, 0.1) == pytest.approx(0.5 + 0.14375)
