"""The engine's goal sequence built all at once (hardware/played_goals.py) against the
:class:`Engine` itself, ticked one tick at a time on the ideal backend: same goals, tick for
tick, through the entry sway, the ramp of the steps and the set alone."""

from __future__ import annotations

import numpy as np
import pytest

from gaitdeck.gait.params import GaitParams
from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware.engine import Engine, EngineConfig, StagedSet
from gaitdeck.hardware.played_goals import clamp_goals, played_goals
from gaitdeck.hardware.ramp_plan import RampPlan
from tests.support.ideal_backend import IdealBackend


def engine_goals(profile, staged: StagedSet, config: EngineConfig, ticks: int) -> np.ndarray:
    """(ticks + 1, 2, 6): the goals the engine sends from open, started at once."""
    backend = IdealBackend()
    engine = Engine(backend, profile, staged, config, clock=lambda: 0.0)
    engine.open()
    engine.submit("stage", staged=staged)
    engine.submit("start")
    for _ in range(ticks):
        engine.heartbeat()
        engine.tick()
    assert engine.state == "walking", engine.reason
    return np.array(backend.goals)


def with_changes(name: str, **changes) -> GaitParams:
    doc = get_preset(name).model_dump(mode="json")
    doc.update(changes)
    return GaitParams.model_validate(doc)


@pytest.mark.parametrize("name, config", [
    ("forward_walk", EngineConfig()),
    ("han_figs_4_9_to_4_11", EngineConfig()),
    ("turn_left", EngineConfig(entry_cycles=0.0)),
    ("side_step_left", EngineConfig(rate_hz=50.0, ramp_cycles=1.0, entry_cycles=1.5)),
])
def test_the_goals_are_the_engines_tick_for_tick(profile, name, config):
    staged = StagedSet.of(get_preset(name), name)
    played = played_goals(profile, staged, RampPlan.of(config), config.rate_hz, 8.0)
    expected = engine_goals(profile, staged, config, played.goal_rad.shape[0] - 1)
    assert played.goal_rad.shape == expected.shape
    np.testing.assert_allclose(played.goal_rad, expected, atol=1e-12, rtol=0)
    assert 0 < played.steady_from < played.goal_rad.shape[0]
    assert (played.weights[played.steady_from:] == [0.0, 0.0, 1.0]).all()
    assert not played.stabilised


def test_the_speed_clamp_is_the_engines(profile):
    """A slow servo limit makes the clamp cut ticks: the sequence's clamp is the engine's."""
    config = EngineConfig(speed_limit_fraction=0.2)
    staged = StagedSet.of(with_changes("forward_walk", frequency=1.2), "fast")
    played = played_goals(profile, staged, RampPlan.of(config), config.rate_hz, 6.0, config.speed_limit_fraction)
    assert played.rate_limited_ticks > 0
    expected = engine_goals(profile, staged, config, played.goal_rad.shape[0] - 1)
    np.testing.assert_allclose(played.goal_rad, expected, atol=1e-12, rtol=0)


def test_gyro_gains_mark_the_sequence_as_closed_loop(profile):
    staged = StagedSet.of(with_changes("forward_walk", gyro_ankle_roll_gain=0.1), "gyro")
    played = played_goals(profile, staged, RampPlan(), 100.0, 2.0)
    assert played.stabilised
    np.testing.assert_allclose(played.gains[-1], [0.0, 0.1, 0.0, 0.0])


def test_clamp_goals_is_the_identity_below_the_limits(profile):
    q = np.zeros((5, 2, 6))
    goal, cut = clamp_goals(profile, q, 0.01)
    assert cut == 0 and np.array_equal(goal, q)


@pytest.mark.parametrize("duration, rate", [(0.0, 100.0), (float("nan"), 100.0), (1.0, 0.0)])
def test_a_bad_duration_or_rate_is_refused_by_name(profile, duration, rate):
    with pytest.raises(ValueError, match="duration_s and rate_hz"):
        played_goals(profile, StagedSet.of(get_preset("forward_walk"), "v"), RampPlan(), rate, duration)
