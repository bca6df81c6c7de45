"""The physics verdict (hardware/physics_verdict.py): the presets walked on the bridge's
robot, the comparison with the plan checked on a walk that is the plan itself moved rigidly,
and the three-valued rule on constructed outcomes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gaitdeck.gait.analysis import analyze
from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware.physics_rollout import PhysicsRobot, RolloutSettings, Trace, Variant
from gaitdeck.hardware.physics_verdict import (
    Outcome, Robustness, SimulationOptions, compare_with_plan, lowpass_path, play, robustness, simulate,
    standard_disturbances, verdict,
)


@pytest.fixture(scope="module")
def robot(profile):
    return PhysicsRobot(profile, RolloutSettings(threads=2))


def test_forward_walk_walks_about_as_far_as_planned(robot, profile):
    params = get_preset("forward_walk")
    plan = analyze(params, profile)
    result = simulate(robot, params, plan)
    assert result.walked and result.fell_at_s is None and result.fell_in is None
    assert result.simulated_s - result.walk_started_s == pytest.approx(10.0, abs=0.011)
    # the plan: forward speed x the walk's time; the robot slips a little (measured 1.278 vs 1.307 m)
    assert result.distance_m == pytest.approx(result.planned_distance_m, rel=0.1)
    assert abs(math.degrees(result.heading_drift_rad)) < 5
    c = result.comparison
    assert c is not None and c.fit_rms_m < 0.01 and c.closest_zmp in ("multimass", "lipm", "exact")
    assert set(c.cop_rms_m) == {"multimass", "lipm", "exact", "multimass_compliant"}
    assert all(0 < v < 0.3 for v in c.cop_rms_m.values()) and c.com_rms_m < 0.03
    # the two part most while the load passes between the soles (measured 51 and 128 mm)
    assert c.cop_rms_by_support_m["single"] < c.cop_rms_by_support_m["double"]
    assert c.cop_path_m.shape[1] == 2 and c.com_path_m.shape[1] == 3
    assert result.peak_torque_nm.shape == (2, 6) and np.all(result.peak_torque_nm <= profile.max_joint_torque_nm * 1.5)
    doc = result.to_dict()
    assert doc["walked"] is True and len(doc["comparison"]["cop_path_m"]) == c.cop_path_m.shape[0]


def test_han_figs_falls_forward_during_the_walk(robot, profile):
    params = get_preset("han_figs_4_9_to_4_11")
    result = simulate(robot, params, analyze(params, profile))
    assert not result.walked and result.fall_kind == "tilted forward" and result.fell_in == "walk"
    assert result.walk_started_s < result.fell_at_s < result.walk_started_s + 10
    assert result.comparison is None
    judged = verdict(result)
    assert judged.value is None and "falls at" in judged.reasons[0]


def test_the_plan_moved_rigidly_compares_to_zero(robot, profile):
    """A walk that is exactly the plan, rotated by 0.3 rad and shifted, every cycle a stride on:
    the alignment finds it, and every residual is ~0 (the phase interpolation and Kabsch)."""
    params = get_preset("forward_walk")
    plan = analyze(params, profile)
    played = play(robot, params, SimulationOptions(walk_s=4.0))
    k = np.arange(1, played.goal_rad.shape[0])
    phase = played.phase_cycles[k]
    period = plan.summary.period_s
    t = (phase % 1.0) * period
    th, shift = 0.3, np.array([1.5, -0.7])
    rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])

    def moved(xy, cycle):  # the plan of cycle c is the first cycle's, one stride on per cycle
        stride = np.array([plan.summary.forward_speed_m_s * period, 0.0])
        return (xy + cycle[:, None] * stride) @ rot.T + shift

    def at(values):
        tt = np.concatenate([plan.time_s, [period]])
        vv = np.concatenate([values, values[:1]])
        return np.column_stack([np.interp(t, tt, vv[:, j]) for j in range(vv.shape[1])])

    cycle = np.floor(phase)
    feet = np.stack([moved(at(plan.feet_in_world[leg, :, :2]), cycle) for leg in (0, 1)], axis=1)
    foot_m = np.concatenate([feet, np.zeros(feet.shape[:2] + (1,))], axis=2)
    com = at(plan.com)
    com_m = np.column_stack([moved(com[:, :2], cycle), com[:, 2]])
    trace = Trace(Variant(), k / 100.0, np.zeros((k.size, 3)), np.tile([1.0, 0, 0, 0], (k.size, 1)), com_m, foot_m,
                  np.zeros((k.size, 2)), np.ones((k.size, 2)), moved(at(plan.zmp_multimass), cycle),
                  np.zeros((k.size, 2, 6)), np.zeros((k.size, 2, 6)), None)
    c = compare_with_plan(played, trace, plan, cycles=2)  # no stiffness: the rigid ZMPs only
    assert c.fit_rms_m < 1e-9 and c.cop_rms_m["multimass"] < 1e-9 and c.com_rms_m < 1e-9
    assert c.cop_rms_by_support_m["single"] < 1e-9 and c.cop_rms_by_support_m["double"] < 1e-9
    assert c.cop_rms_m["lipm"] > 1e-4  # the other ZMPs are not the one walked
    # the drawn path is the last whole cycle's, back in the plan's frame: the plan's own ZMP
    steady = cycle[played.steady_from - 1:]
    last = np.nonzero(cycle == steady.max() - 1)[0]
    np.testing.assert_allclose(c.cop_path_m, at(plan.zmp_multimass)[last], atol=1e-9)
    # a 10 Hz, 20 mm wobble of the measured COP: RMS 14 mm, 1.8 mm left below 3 Hz (the window's
    # ends leak), all of it kept below 20 Hz
    wobble = 0.02 * np.sin(2 * np.pi * 10.0 * trace.time_s)
    shaken = dataclasses.replace(trace, cop_m=trace.cop_m + np.column_stack([wobble, 0 * wobble]))
    raw = compare_with_plan(played, shaken, plan, cycles=2).cop_rms_m["multimass"]
    assert raw == pytest.approx(0.02 / math.sqrt(2), rel=0.02)
    assert compare_with_plan(played, shaken, plan, cycles=2, cop_cutoff_hz=3.0).cop_rms_m["multimass"] < 3e-3  # leaks at the ends
    assert compare_with_plan(played, shaken, plan, cycles=2, cop_cutoff_hz=20.0).cop_rms_m["multimass"] == \
        pytest.approx(raw, rel=1e-3)


def test_lowpass_path_keeps_the_trend_and_the_slow_part():
    t = np.arange(401) / 100.0  # 0..4 s: the trend's line runs through both ends
    slow, fast = 0.05 * np.sin(np.pi * t), 0.02 * np.sin(20 * np.pi * t)
    path = np.column_stack([0.3 * t + slow + fast, -0.1 * t + fast])
    path[[50, 51, 200], :] = np.nan  # no foot loaded: bridged
    out = lowpass_path(t, path, 3.0)
    assert np.isfinite(out).all()
    np.testing.assert_allclose(out[:, 0], 0.3 * t + slow, atol=2e-3)
    np.testing.assert_allclose(out[:, 1], -0.1 * t, atol=2e-3)
    np.testing.assert_allclose(lowpass_path(t, np.nan_to_num(path), 1e3), np.nan_to_num(path), atol=1e-12)


def test_the_standard_disturbances(robot, profile):
    params = get_preset("march_in_place")
    played = play(robot, params, SimulationOptions(walk_s=4.0))
    variants = standard_disturbances(params, played, 3.0)
    assert len(variants) == 10 and len({v.name for v in variants}) == 10
    pushes = [v for v in variants if any(v.push_n_s)]
    assert len(pushes) == 4 and all(np.linalg.norm(v.push_n_s) == pytest.approx(3.0) for v in pushes)
    assert all(v.push_at_s > played.steady_from / 100.0 for v in pushes)


def test_robustness_counts_every_disturbance_and_the_mid_gait_join(robot, profile):
    params = get_preset("march_in_place")
    plan = analyze(params, profile)
    options = SimulationOptions(walk_s=4.0)
    robust = robustness(robot, params, plan, options)
    assert robust.total == 11 and [o.kind for o in robust.outcomes].count("model") == 7
    assert robust.outcomes[-1].name == "joining mid-gait"
    assert robust.survived == sum(o.walked for o in robust.outcomes) and 0 <= robust.survived <= 11
    judged = verdict(simulate(robot, params, plan, options), robust)
    assert judged.value in ("walks_robustly", "marginal", "falls") and f"of {robust.total}" in judged.reasons[-1]


def _result(walked: bool):
    class R:  # the fields verdict() reads
        simulated_s, walk_started_s, fell_at_s, fall_kind, fell_in = 16.0, 6.0, (None if walked else 7.5), \
            (None if walked else "tilted left"), (None if walked else "walk")
    R.walked = walked
    return R


@pytest.mark.parametrize("nominal, model, expected", [
    (True, [True, True], "walks_robustly"),
    (True, [True, False], "marginal"),
    (False, [False, True], "marginal"),
    (False, [False, False], "falls"),
])
def test_the_three_valued_rule(nominal, model, expected):
    outcomes = [Outcome(f"m{i}", "model", w, None if w else 8.0, None if w else "sank") for i, w in enumerate(model)]
    outcomes.append(Outcome("push", "push", False, 9.0, "tilted right"))  # a push never decides it
    judged = verdict(_result(nominal), Robustness(tuple(outcomes)))
    assert judged.value == expected
    assert judged.reasons[-1] == f"survives {sum(model)} of 3 disturbances"
    if expected == "marginal":
        assert "m1" in judged.reasons[1] or "m0" in judged.reasons[1]


@pytest.mark.parametrize("key, value", [("walk_s", 0.0), ("walk_s", math.inf), ("push_n_s", -1.0),
                                        ("compare_cycles", 0)])
def test_bad_simulation_options_are_refused_by_name(key, value):
    with pytest.raises(ValueError, match=key):
        SimulationOptions(**{key: value})


@pytest.mark.parametrize("offsets", [{}, {"roll_below_m": 0.02, "ankle_gap_m": 0.015},
                                     {"ankle_side_m": 0.012, "knee_forward_m": 0.01}],
                         ids=["closed form", "numerical IK", "numerical IK, each leg its own chain"])
def test_an_imported_robot_walks_its_fitted_presets_in_physics(offsets):
    """A robot imported from its URDF (tests/kinematics/urdf_robots.py): the MuJoCo robot built
    from the profile walks the fitted march and forward walk for 10 s, about as far as planned;
    one whose hip and ankle axes do not meet too (the numerical IK's goals), and one whose
    ankles sit beside the hips' pitch planes (the left leg's chain the right one's mirror)."""
    from gaitdeck.gait.scaled_presets import fitted_preset
    from gaitdeck.kinematics.profile import profile_from_dict
    from gaitdeck.kinematics.urdf_import import import_urdf

    from ..kinematics.urdf_robots import Variant, humanoid_urdf

    bot = profile_from_dict(import_urdf(humanoid_urdf(Variant(seed=3, arms_and_head=True, **offsets)),
                                        "t.urdf").document)
    assert bot.ik_solver == ("numerical" if offsets else "closed_form")
    assert bot.legs_share_chain == ("ankle_side_m" not in offsets)
    robot = PhysicsRobot(bot)
    for name in ("march_in_place", "forward_walk"):
        params = fitted_preset(name, bot)
        result = simulate(robot, params, analyze(params, bot))
        assert result.walked, (name, result.fell_at_s, result.fall_kind)
        assert result.distance_m == pytest.approx(result.planned_distance_m, abs=0.1 + 0.15 * result.planned_distance_m)
