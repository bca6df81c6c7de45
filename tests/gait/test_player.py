"""The gait player (gait/player.py): the joint goals the bridge sends.

Checked against ``gait.analysis.analyze`` (the dashboard's preview) at its sample phases,
``gait.trajectory.feet_trajectory`` for the feet of each set (the two share the term table and
the feet rule; the player evaluates by phase and blends sets), and the leg FK
(kinematics/leg_fk.py) of the goals for where the feet end up. Blends
are checked for linearity, continuity (goal steps shrink with the time step) and for the zero
slope of smoothstep at both ends of a ramp.
"""

import math

import numpy as np
import pytest

from gaitdeck.gait.analysis import analyze
from gaitdeck.gait.params import AXES, GaitParams
from gaitdeck.gait.presets import all_presets, get_preset
from gaitdeck.gait.trajectory import feet_trajectory
from gaitdeck.gait.player import (
    SCALARS, CompiledGait, Mixture, feet_in_walk, hip_y_of, joint_goals, smoothstep, stand_params,
)
from gaitdeck.kinematics.errors import UnreachablePoseError
from gaitdeck.kinematics.leg_fk import foot_pose_in_hip

PRESETS = all_presets()


def with_changes(name: str, **changes) -> GaitParams:
    doc = get_preset(name).model_dump(mode="json")
    doc.update(changes)
    return GaitParams.model_validate(doc)


def goals(profile, parts, weights, phases):
    phases = np.atleast_1d(np.asarray(phases, dtype=float))
    weights = np.broadcast_to(np.asarray(weights, dtype=float), (phases.shape[0], len(parts)))
    return joint_goals(profile, hip_y_of(profile), tuple(parts), weights, phases)


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def feet_by_fk(profile, q, hip_height, torso_pitch):
    """Each foot's position (2, N, 3) and rotation (2, N, 3, 3) in the walking frame, from the
    FK of the joint angles: hip i at (0, hip_y_i, H) under a pelvis pitched by torso_pitch."""
    r = rot_y(torso_pitch)
    pos = np.empty(q.shape[:2] + (3,))
    rot = np.empty(q.shape[:2] + (3, 3))
    for leg, y in enumerate(hip_y_of(profile)):
        h = foot_pose_in_hip(profile, q[leg])
        pos[leg] = np.array([0.0, y, hip_height]) + h[:, :3, 3] @ r.T
        rot[leg] = r @ h[:, :3, :3]
    return pos, rot


def rot_z(yaw):
    out = np.zeros(np.shape(yaw) + (3, 3))
    out[..., 0, 0] = out[..., 1, 1] = np.cos(yaw)
    out[..., 0, 1] = -np.sin(yaw)
    out[..., 1, 0] = np.sin(yaw)
    out[..., 2, 2] = 1.0
    return out


# ---------------------------------------------------------------------------- one set


@pytest.mark.parametrize("name", list(PRESETS))
def test_single_set_matches_the_analysis_at_its_samples(profile, name):
    """The bridge plays exactly what the dashboard previews: at the analysis's sample times
    (phase = f t) the goals are its joint angles and the feet its walking-frame feet."""
    params = PRESETS[name]
    result = analyze(params, profile)
    phases = result.time_s * params.frequency
    gait = CompiledGait.of(params, name)
    q, excess = goals(profile, [gait], [1.0], phases)
    np.testing.assert_allclose(q, result.joint_angles, atol=1e-9)
    np.testing.assert_allclose(excess, result.joint_limit_excess, atol=1e-12)
    pos, yaw, scal = feet_in_walk((gait,), np.ones((phases.size, 1)), phases)
    np.testing.assert_allclose(pos, result.feet_in_walk[..., :3], atol=1e-12)
    np.testing.assert_allclose(yaw, result.feet_in_walk[..., 3], atol=1e-12)
    assert scal.shape == (phases.size, len(SCALARS))
    np.testing.assert_allclose(scal[:, 0], params.frequency)


@pytest.mark.parametrize("name", ["forward_walk", "turn_left", "side_step_left"])
def test_fk_of_the_goals_puts_the_feet_where_the_trajectory_says(profile, name):
    """FK (Eq. 2.9) of the goals at off-grid phases: positions and yaw of gait.trajectory."""
    params = PRESETS[name]
    phases = np.linspace(0.0, 3.0, 173)  # several cycles, not on any sample grid
    q, excess = goals(profile, [CompiledGait.of(params)], [1.0], phases)
    assert not excess.any()
    feet = feet_trajectory(params, phases / params.frequency)
    pos, rot = feet_by_fk(profile, q, params.hip_height, params.torso_pitch)
    np.testing.assert_allclose(pos, feet.position_in_walk, atol=1e-9)
    np.testing.assert_allclose(rot, rot_z(feet.yaw_in_walk), atol=1e-9)


def test_goals_are_periodic_in_the_phase(profile):
    params = PRESETS["forward_walk"]
    gait = CompiledGait.of(params)
    phases = np.linspace(0.0, 1.0, 37)
    q0, _ = goals(profile, [gait], [1.0], phases)
    q5, _ = goals(profile, [gait], [1.0], phases + 5.0)
    np.testing.assert_allclose(q0, q5, atol=1e-9)


def test_anti_phase_left_foot_is_half_a_cycle_later():
    params = PRESETS["forward_walk"]  # x and z anti-phase with even and odd multiples, y in phase
    gait = CompiledGait.of(params)
    p = np.linspace(0.0, 1.0, 41)
    pos, _, _ = feet_in_walk((gait,), np.ones((p.size, 1)), p)
    later, _, _ = feet_in_walk((gait,), np.ones((p.size, 1)), p + 0.5)
    np.testing.assert_allclose(pos[1, :, 0], later[0, :, 0], atol=1e-12)  # x
    np.testing.assert_allclose(pos[1, :, 2], later[0, :, 2], atol=1e-12)  # z lift
    # y in phase: the same sway on both feet, each about its own side
    np.testing.assert_allclose(pos[1, :, 1] - pos[0, :, 1], params.stance_width, atol=1e-12)


# ---------------------------------------------------------------------------- the stand pose


@pytest.mark.parametrize("name", list(PRESETS))
def test_stand_params_keep_the_body_and_zero_the_motion(name):
    params = PRESETS[name]
    stand = stand_params(params)
    for axis in AXES:
        assert [t.amplitude for t in stand.axis(axis).terms] == [0.0] * len(params.axis(axis).terms)
        assert [t.multiple for t in stand.axis(axis).terms] == [t.multiple for t in params.axis(axis).terms]
    assert stand.z_ground_offset == 0.0
    for field in ("frequency", "stance_width", "x_offset", "hip_height", "torso_pitch",
                  "gyro_hip_roll_gain", "gyro_ankle_roll_gain", "gyro_hip_pitch_gain", "gyro_ankle_pitch_gain"):
        assert getattr(stand, field) == getattr(params, field)


def test_stand_pose_has_both_feet_flat_under_the_hips(profile):
    params = with_changes("forward_walk", torso_pitch=0.1, x_offset=0.02, stance_width=0.2)
    stand = CompiledGait.of(stand_params(params), "stand")
    phases = np.array([0.0, 0.13, 0.5, 2.71])
    q, excess = goals(profile, [stand], [1.0], phases)
    assert not excess.any()
    np.testing.assert_allclose(q, np.broadcast_to(q[:, :1], q.shape), atol=1e-12)  # whatever the phase
    pos, rot = feet_by_fk(profile, q, params.hip_height, params.torso_pitch)
    expected = np.array([[0.02, -0.1, 0.0], [0.02, 0.1, 0.0]])
    np.testing.assert_allclose(pos, np.broadcast_to(expected[:, None], pos.shape), atol=1e-9)
    np.testing.assert_allclose(rot, np.broadcast_to(np.eye(3), rot.shape), atol=1e-9)  # soles flat, no yaw


# ---------------------------------------------------------------------------- mixtures


def test_blend_to_weights():
    a, b, c = (CompiledGait.of(PRESETS[n], n) for n in ("march_in_place", "forward_walk", "turn_left"))
    m = Mixture.single(a)
    assert m.blend_to(b, 0.0).parts == (a,) and m.blend_to(b, 0.0).weights == (1.0,)
    assert m.blend_to(b, 1.0).parts == (b,) and m.blend_to(b, 1.0).weights == (1.0,)
    assert m.blend_to(b, 1.7).parts == (b,)  # clipped
    assert m.blend_to(b, -0.5).parts == (a,)
    half = m.blend_to(b, 0.5)
    assert half.parts == (a, b) and half.weights == pytest.approx((0.5, 0.5))
    three = half.blend_to(c, 0.25)
    assert three.parts == (a, b, c) and three.weights == pytest.approx((0.375, 0.375, 0.25))
    assert sum(three.weights) == pytest.approx(1.0)
    back = three.blend_to(a, 0.5)  # a target already in the mixture gathers its weight
    assert back.parts == (a, b, c) and back.weights == pytest.approx((0.6875, 0.1875, 0.125))
    assert back.dominant is a
    assert three.blend_to(b, 1.0).parts == (b,)


def test_mixture_scalars_are_weighted_sums():
    p = with_changes("march_in_place", frequency=0.9, stance_width=0.2, hip_height=0.6, gyro_hip_roll_gain=0.1)
    a, b = CompiledGait.of(PRESETS["forward_walk"]), CompiledGait.of(p)
    m = Mixture.single(a).blend_to(b, 0.3)
    expected = {"frequency": 0.7 * 0.666667 + 0.3 * 0.9, "stance_width": 0.7 * 0.18 + 0.3 * 0.2,
                "x_offset": 0.7 * 0.03, "hip_height": 0.7 * 0.59 + 0.3 * 0.6, "gyro_hip_roll_gain": 0.03}
    s = dict(zip(SCALARS, m.scalars()))
    for k, v in expected.items():
        assert s[k] == pytest.approx(v, abs=1e-12), k
    assert m.frequency_hz == pytest.approx(expected["frequency"])


def test_blend_of_sets_with_different_terms_and_frequencies_is_the_parameter_interpolation():
    """Sets with 5 x terms and none, different frequencies and offsets: a blend at weight a is
    (1 - a) A + a B for x, y and yaw, and the clipped blend of the raw lifts in z; each set's own
    feet from gait.trajectory at its own time phase / f."""
    sa = PRESETS["forward_walk"]
    sb = with_changes("side_step_left", frequency=0.9)
    assert len(sa.x.terms) == 5 and len(sb.x.terms) == 0 and len(sb.y.terms) == 6
    ga, gb = CompiledGait.of(sa), CompiledGait.of(sb)
    phases = np.linspace(0.0, 2.0, 57)
    for a in (0.0, 0.2, 0.5, 0.93, 1.0):
        w = np.tile([1 - a, a], (phases.size, 1))
        pos, yaw, _ = feet_in_walk((ga, gb), w, phases)
        fa, fb = feet_trajectory(sa, phases / sa.frequency), feet_trajectory(sb, phases / sb.frequency)
        lin = (1 - a) * fa.position_in_walk + a * fb.position_in_walk
        np.testing.assert_allclose(pos[..., :2], lin[..., :2], atol=1e-12)
        np.testing.assert_allclose(yaw, (1 - a) * fa.yaw_in_walk + a * fb.yaw_in_walk, atol=1e-12)
        raw = (1 - a) * fa.raw_lift + a * fb.raw_lift
        np.testing.assert_allclose(pos[..., 2], np.maximum(raw, 0.0), atol=1e-12)


def test_per_sample_weights_and_body_scalars(profile):
    """A ramp's samples each have their own weights, hence hip height and pitch: the vectorised
    goals equal the goals computed one sample at a time."""
    sa = PRESETS["forward_walk"]
    sb = with_changes("march_in_place", hip_height=0.62, torso_pitch=0.08, frequency=0.8)
    ga, gb = CompiledGait.of(sa), CompiledGait.of(sb)
    phases = np.linspace(3.0, 5.0, 41)
    a = smoothstep((phases - 3.0) / 2.0)
    w = np.stack([1 - a, a], axis=1)
    q, _ = goals(profile, [ga, gb], w, phases)
    for i in range(0, phases.size, 5):
        qi, _ = goals(profile, [ga, gb], w[i:i + 1], phases[i:i + 1])
        np.testing.assert_allclose(q[:, i], qi[:, 0], atol=1e-12)
    # the ends are the sets themselves
    np.testing.assert_allclose(q[:, 0], goals(profile, [ga], [1.0], phases[:1])[0][:, 0], atol=1e-12)
    np.testing.assert_allclose(q[:, -1], goals(profile, [gb], [1.0], phases[-1:])[0][:, 0], atol=1e-12)
    pos, rot = feet_by_fk(profile, q[:, -1:], 0.62, 0.08)
    feet = feet_trajectory(sb, phases[-1:] / sb.frequency)
    np.testing.assert_allclose(pos, feet.position_in_walk, atol=1e-9)


def ramp_goals_at(profile, start, target, b, cycles, rate_hz):
    """Goals of a ramp played at rate_hz from phase b, the phase at the blended frequency."""
    fa, fb = start.scalars[0], target.scalars[0]
    phases, ws = [], []
    p = b
    while True:
        a = float(smoothstep((p - b) / cycles))
        phases.append(p)
        ws.append([1 - a, a])
        if a >= 1.0:
            break
        p += ((1 - a) * fa + a * fb) / rate_hz
    # a cycle of each set around the ramp, at the same rate
    q, _ = goals(profile, [start, target], np.array(ws), np.array(phases))
    return q, np.array(phases)


def test_ramp_is_continuous_with_continuous_speed(profile):
    """Goal steps of a ramp shrink in proportion to the time step (no jump), and at both ends the
    ramp moves like the set it leaves or joins (smoothstep has zero slope there)."""
    start = CompiledGait.of(PRESETS["march_in_place"])
    target = CompiledGait.of(with_changes("forward_walk", frequency=0.8))
    steps = {}
    for rate in (100.0, 1000.0):
        q, phases = ramp_goals_at(profile, start, target, 4.0, 2.0, rate)
        steps[rate] = np.abs(np.diff(q, axis=1)).max()
        if rate == 1000.0:
            v_ramp_start = (q[:, 1] - q[:, 0]) * rate
            v_ramp_end = (q[:, -1] - q[:, -2]) * rate
            qs, _ = goals(profile, [start], [1.0], [4.0, 4.0 + start.scalars[0] / rate])
            qt, _ = goals(profile, [target], [1.0], [phases[-1] - target.scalars[0] / rate, phases[-1]])
            np.testing.assert_allclose(v_ramp_start, (qs[:, 1] - qs[:, 0]) * rate, atol=2e-3)
            np.testing.assert_allclose(v_ramp_end, (qt[:, 1] - qt[:, 0]) * rate, atol=2e-3)
    assert steps[1000.0] < 0.15 * steps[100.0]
    assert steps[100.0] < 0.05  # rad per 10 ms tick: far below a servo's 0.025-0.076


# ---------------------------------------------------------------------------- helpers, edges


def test_smoothstep():
    x = np.linspace(0.0, 1.0, 101)
    y = smoothstep(x)
    assert y[0] == 0.0 and y[-1] == 1.0 and y[50] == pytest.approx(0.5)
    assert np.all(np.diff(y) > 0)
    assert smoothstep(-3.0) == 0.0 and smoothstep(7.0) == 1.0
    h = 1e-6
    assert (smoothstep(h) - smoothstep(0.0)) / h < 1e-5
    assert (smoothstep(1.0) - smoothstep(1.0 - h)) / h < 1e-5
    np.testing.assert_allclose(y, 3 * x**2 - 2 * x**3, atol=1e-15)


def test_hip_y(profile):
    y = hip_y_of(profile)
    assert y[0] < 0 < y[1]
    assert y[1] - y[0] == pytest.approx(profile.hip_spacing_m)


def test_limit_excess_is_reported_not_hidden(profile):
    low = with_changes("march_in_place", hip_height=0.45)  # deep squat: past the knee limit
    q, excess = goals(profile, [CompiledGait.of(low)], [1.0], np.linspace(0, 1, 11))
    knee = 3
    assert excess[..., knee].max() > 0.1
    np.testing.assert_allclose(excess[..., knee], np.maximum(0.0, q[..., knee] - profile.joint_max_rad[knee]),
                               atol=1e-12)


def test_unreachable_pose_raises(profile):
    tall = with_changes("march_in_place", hip_height=1.0)  # longer than the leg
    with pytest.raises(UnreachablePoseError):
        goals(profile, [CompiledGait.of(tall)], [1.0], [0.25])


def test_compiled_weights_follow_the_leg_relation():
    gait = CompiledGait.of(PRESETS["side_step_left"])  # y: in-phase sway + anti-phase terms of multiples 1..5
    y_rows = gait.weights[:, 2:4]
    terms = PRESETS["side_step_left"].y.terms
    rows = y_rows[np.any(y_rows != 0, axis=1)]
    assert rows.shape[0] == len(terms)
    for row, t in zip(rows, terms):
        anti = (t.legs or "in_phase") == "anti_phase"
        assert row[0] == t.amplitude
        assert row[1] == (-t.amplitude if anti and t.multiple % 2 else t.amplitude)


# ---------------------------------------------------------------------------- the entry sway


@pytest.mark.parametrize("name", list(PRESETS))
def test_sway_params_keep_both_feet_down_and_together(name):
    """The entry from stand (engine: entry_cycles) sways the body over the feet with both on
    the ground: no lift, and no motion of one foot relative to the other (that would be the
    legs fighting in double support, section 4.3), only the common lateral sway."""
    from gaitdeck.gait.player import sway_params

    params = PRESETS[name]
    sway = sway_params(params)
    t = np.linspace(0.0, 2.0 / params.frequency, 301)
    feet = feet_trajectory(sway, t)
    assert feet.contact.all() and not feet.position_in_walk[..., 2].any()
    rel = feet.position_in_walk[1] - feet.position_in_walk[0]  # left foot seen from the right one
    np.testing.assert_allclose(rel, np.broadcast_to([0.0, params.stance_width, 0.0], rel.shape), atol=1e-12)
    np.testing.assert_allclose(feet.yaw_in_walk, 0.0, atol=1e-12)
    # the common sway of the set is kept: the right foot's lateral motion as in the set, less
    # the relative (stepping) part shared out between the feet
    full = feet_trajectory(params, t)
    common = (full.position_in_walk[0, :, 1] + full.position_in_walk[1, :, 1]) / 2
    np.testing.assert_allclose((feet.position_in_walk[0, :, 1] + feet.position_in_walk[1, :, 1]) / 2, common,
                               atol=1e-12)


def test_a_compiled_gait_carries_its_own_torque_table(profile):
    """The feed-forward torque travels with the gait it was predicted for: (2, n, 6) [N m] at n
    phases evenly over the cycle, looked up by the phase's sample."""
    params = get_preset("forward_walk")
    n = 8
    table = np.arange(n, dtype=float)[None, :, None] * np.ones((2, n, 6))
    gait = CompiledGait.of(params, "v", table)
    for phase, i in ((0.0, 0), (0.124, 0), (0.125, 1), (0.99, 7), (3.5, 4), (-0.25, 6)):
        np.testing.assert_array_equal(gait.torque_at(phase), np.full((2, 6), float(i)))
    assert CompiledGait.of(params, "v").torque_at(0.3) is None
    with pytest.raises(ValueError, match="torque_nm"):
        CompiledGait.of(params, "v", np.zeros((2, 6)))
