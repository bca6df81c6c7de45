"""Rollouts with no Python per physics step (hardware/physics_rollout.py) against the engine's
own tick-by-tick loop on the physics backend: same model, same start, same goals, so the same
robot to rounding; and the variants (friction, mass, latency, a push) against what they do."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaitdeck.gait.params import GaitParams
from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware.backends.physics import PhysicsBackend
from gaitdeck.hardware.engine import Engine, EngineConfig, StagedSet
from gaitdeck.hardware.physics_rollout import Cancelled, PhysicsRobot, RolloutSettings, Variant
from gaitdeck.hardware.played_goals import played_goals
from gaitdeck.hardware.ramp_plan import RampPlan


def engine_loop(profile, staged, config, ticks):
    """The bridge's way: Engine.tick on a PhysicsBackend, one tick at a time."""
    backend = PhysicsBackend(profile)
    engine = Engine(backend, profile, staged, config, clock=lambda: 0.0)
    engine.open()
    engine.submit("stage", staged=staged)
    engine.submit("start")
    rows = []
    for _ in range(ticks):
        engine.heartbeat()
        engine.tick()
        m = engine.measurement
        rows.append((m.torso_position_m.copy(), m.cop_m if m.cop_m is not None else np.full(2, np.nan),
                     m.foot_force_n.copy(), m.fallen, m.current_a.copy()))
    return rows, engine


def with_changes(name: str, **changes) -> GaitParams:
    doc = get_preset(name).model_dump(mode="json")
    doc.update(changes)
    return GaitParams.model_validate(doc)


@pytest.fixture(scope="module")
def forward_walk(profile):
    staged = StagedSet.of(get_preset("forward_walk"), "fw")
    return staged, played_goals(profile, staged, RampPlan(), 100.0, 9.0)


@pytest.mark.parametrize("name", ["forward_walk", "han_figs_4_9_to_4_11"])
def test_a_rollout_is_the_engines_loop_on_the_backend(profile, name):
    staged = StagedSet.of(get_preset(name), name)
    config = EngineConfig()
    played = played_goals(profile, staged, RampPlan.of(config), config.rate_hz, 9.0)
    rows, engine = engine_loop(profile, staged, config, played.goal_rad.shape[0] - 1)
    fallen = [r[3] for r in rows]
    for chunk_s, atol in ((1.0, 1e-9), (0.7, 1e-5)):  # a chunk boundary: the solver's warm start (module doc)
        trace = PhysicsRobot(profile, RolloutSettings(chunk_s=chunk_s)).rollout(played)[0]
        k = trace.time_s.shape[0] if trace.walked else round(trace.fallen_at_s * 100) - 50  # until 0.5 s before a fall
        pelvis = np.array([r[0] for r in rows[:k]])
        cop = np.array([r[1] for r in rows[:k]])
        np.testing.assert_allclose(trace.pelvis_m[:k], pelvis, atol=atol)
        np.testing.assert_allclose(trace.cop_m[:k], cop, atol=atol)  # NaN where airborne, in both
        if trace.walked:
            assert not any(fallen) and engine.state == "walking"
        else:  # han_figs falls forward in this model (its feet slide in double support)
            assert abs(fallen.index(True) + 1 - round(trace.fallen_at_s * 100)) <= 5
            assert trace.fall_kind == "tilted forward" and trace.time_s[-1] < 9.0


def test_the_torques_are_the_backends_currents(profile):
    """Peak |torque| per tick bounds the backend's end-of-tick motor torque (from its current)."""
    staged = StagedSet.of(get_preset("forward_walk"), "fw")
    played = played_goals(profile, staged, RampPlan(), 100.0, 4.0)
    trace = PhysicsRobot(profile).rollout(played)[0]
    rows, _ = engine_loop(profile, staged, EngineConfig(), played.goal_rad.shape[0] - 1)
    acts = profile.actuators
    standby = np.array([a.servos * a.servo.standby_current_a for a in acts])
    amp_per_nm = np.array([1.0 / (a.gear_ratio * a.servo.torque_constant_nm_per_a) for a in acts])
    tau_end = (np.array([r[4] for r in rows]) - standby) / amp_per_nm
    np.testing.assert_allclose(np.abs(trace.torque_nm), tau_end, atol=1e-9)
    assert np.all(trace.torque_peak_nm >= tau_end - 1e-9)
    assert np.all(trace.torque_peak_nm <= profile.max_joint_torque_nm * 1.5)


def test_a_closed_loop_stabiliser_rolls_out_tick_by_tick(profile):
    staged = StagedSet.of(with_changes("forward_walk", gyro_ankle_roll_gain=0.1, gyro_ankle_pitch_gain=0.05), "gyro")
    config = EngineConfig()
    played = played_goals(profile, staged, RampPlan.of(config), config.rate_hz, 3.0)
    assert played.stabilised
    trace = PhysicsRobot(profile).rollout(played)[0]
    rows, _ = engine_loop(profile, staged, config, played.goal_rad.shape[0] - 1)
    np.testing.assert_allclose(trace.pelvis_m, np.array([r[0] for r in rows]), atol=1e-5)  # chunks of one tick


def test_variants_roll_out_in_one_batch(profile, forward_walk):
    staged, played = forward_walk
    robot = PhysicsRobot(profile, RolloutSettings(threads=2))
    variants = (Variant(), Variant("slippery", friction_scale=0.02), Variant("heavy", mass_scale=1.1),
                Variant("late", latency_ticks=2), Variant("shove", push_n_s=(0.0, 60.0, 0.0), push_at_s=7.0))
    nominal, slippery, heavy, late, shove = robot.rollout(played, variants)
    alone = robot.rollout(played)[0]
    np.testing.assert_allclose(nominal.pelvis_m, alone.pelvis_m, atol=1e-12)  # the batch does not mix them
    assert nominal.walked
    assert not slippery.walked or np.abs(slippery.pelvis_m[-1, :2] - nominal.pelvis_m[-1, :2]).max() > 0.02
    assert np.abs(heavy.pelvis_m - nominal.pelvis_m[:heavy.pelvis_m.shape[0]]).max() > 1e-4
    # two ticks late: until the steps start, the delayed goals trail the nominal ones by two ticks
    assert np.abs(late.pelvis_m[:50] - nominal.pelvis_m[:50]).max() > 0
    before = shove.time_s < 7.0
    np.testing.assert_allclose(shove.pelvis_m[before], nominal.pelvis_m[:shove.time_s.shape[0]][before], atol=1e-12)
    assert not shove.walked or np.abs(shove.pelvis_m[-1, 1] - nominal.pelvis_m[-1, 1]) > 0.01


def test_a_fallen_variant_stops_early_and_cancelling_stops_all(profile, forward_walk):
    staged, played = forward_walk
    robot = PhysicsRobot(profile, RolloutSettings(chunk_s=0.5))
    push = robot.rollout(played, (Variant("kick", push_n_s=(0.0, 400.0, 0.0), push_at_s=1.0),))[0]
    assert not push.walked and push.fallen_at_s < 4.0 and push.time_s[-1] < played.time_s[-1]
    calls = []
    with pytest.raises(Cancelled):
        robot.rollout(played, cancelled=lambda: calls.append(1) or len(calls) > 3)
    assert len(calls) == 4


def test_a_bad_variant_is_refused_by_name():
    for key, value in (("friction_scale", 0.0), ("mass_scale", -1.0), ("latency_ticks", 11),
                       ("push_n_s", (0.0, math.nan, 0.0))):
        with pytest.raises(ValueError, match=key):
            Variant("bad", **{key: value})
