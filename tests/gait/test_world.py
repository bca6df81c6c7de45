"""World integration (gait/world.py) and the world quantities of analyze().

Planar poses are checked against 3x3 homogeneous matrices; the walking-frame motion of the
presets against the pinned-foot rule worked out here from the feet trajectories.
"""

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gaitdeck.gait.analysis import analyze, coerce_params
from gaitdeck.gait.contact_events import contact_schedule
from gaitdeck.gait.world import planar_compose, planar_inverse, walk_plan
from gaitdeck.gait.analysis_options import AnalysisOptions
from gaitdeck.gait.presets import PRESET_DESCRIPTIONS, get_preset
from gaitdeck.gait.trajectory import feet_trajectory

from .references import double_support_slip, integrate_world, se2_compose, se2_inverse, stance_schedule


def _mat(p):
    c, s = math.cos(p[2]), math.sin(p[2])
    return np.array([[c, -s, p[0]], [s, c, p[1]], [0.0, 0.0, 1.0]])


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


pose = st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-6.3, 6.3)).map(np.array)


# --------------------------------------------------------------------------- SE(2)


@settings(max_examples=60, deadline=None)
@given(a=pose, b=pose, c=pose)
def test_se2_against_matrices(a, b, c):
    ab = se2_compose(a, b)
    m = _mat(a) @ _mat(b)
    np.testing.assert_allclose(ab[:2], m[:2, 2], atol=1e-12)
    assert math.cos(ab[2]) == pytest.approx(m[0, 0], abs=1e-12)
    assert math.sin(ab[2]) == pytest.approx(m[1, 0], abs=1e-12)
    inv = se2_inverse(a)
    mi = np.linalg.inv(_mat(a))
    np.testing.assert_allclose(inv[:2], mi[:2, 2], atol=1e-12)
    assert inv[2] == -a[2]
    # round trips and associativity
    np.testing.assert_allclose(se2_compose(a, inv), np.zeros(3), atol=1e-12)
    np.testing.assert_allclose(se2_compose(inv, a), np.zeros(3), atol=1e-12)
    np.testing.assert_allclose(se2_inverse(inv), a, atol=1e-12)
    np.testing.assert_allclose(se2_compose(se2_compose(a, b), c), se2_compose(a, se2_compose(b, c)), atol=1e-11)
    np.testing.assert_allclose(se2_compose(ab, se2_inverse(b)), a, atol=1e-11)
    np.testing.assert_allclose(se2_inverse(ab), se2_compose(se2_inverse(b), inv), atol=1e-11)


@settings(max_examples=20, deadline=None)
@given(arr=arrays(np.float64, (2, 7, 3), elements=st.floats(-3, 3)))
def test_se2_vectorised_and_broadcast(arr):
    a, b = arr
    out = se2_compose(a, b)
    for i in range(7):
        np.testing.assert_allclose(out[i], se2_compose(a[i], b[i]), atol=1e-12)
    one = se2_compose(a[0], b)  # (3,) with (7, 3)
    assert one.shape == (7, 3)
    np.testing.assert_allclose(se2_compose(se2_inverse(a), se2_compose(a, b)), b, atol=1e-11)


# --------------------------------------------------------------------------- stance schedule


def test_stance_schedule_picks_the_older_foot():
    right = [1, 1, 1, 1, 0, 0, 1, 1, 1, 0, 0, 1]
    left = [0, 0, 1, 1, 1, 1, 1, 1, 0, 0, 1, 1]
    contact = np.array([right, left], dtype=bool)
    stance, touchdown = stance_schedule(contact)
    # 0..1 right alone; 2..3 both, right older; 4..5 left; 6..7 both, left older (down since 2);
    # 8 right; 9 flight; 10 left; 11 both, left older (touched down at 10, right at 11)
    assert stance.tolist() == [0, 0, 0, 0, 1, 1, 1, 1, 0, -1, 1, 1]
    assert touchdown[0].tolist()[:4] == [0, 0, 0, 0] and touchdown[0, 6] == 6 and touchdown[0, 11] == 11
    assert touchdown[1, 1] == -1 and touchdown[1, 2] == 2 and touchdown[1, 7] == 2 and touchdown[1, 10] == 10


def test_stance_schedule_ties_go_right_and_none_is_minus_one():
    contact = np.array([[1, 1, 0, 0, 1], [1, 1, 0, 0, 1]], dtype=bool)
    stance, touchdown = stance_schedule(contact)
    assert stance.tolist() == [0, 0, -1, -1, 0]
    assert touchdown.shape == (2, 5)


# --------------------------------------------------------------------------- slip / integration


def test_double_support_slip_measures_relative_motion():
    m = 10
    feet = np.zeros((2, m, 3))
    feet[1, :, 1] = 0.2
    contact = np.zeros((2, m), dtype=bool)
    contact[0, :] = True
    contact[1, 3:7] = True  # double support over samples 3..6
    feet[1, 3:7, 0] = [0.0, 0.001, 0.003, 0.004]  # the left sole slides 4 mm forward
    feet[1, 8:, 0] = 0.5  # a motion outside double support does not count
    slip, i = double_support_slip(feet, contact)
    assert slip == pytest.approx(0.004, abs=1e-12) and i == 6
    feet[:, :, 0] += np.linspace(0, 1, m)  # a common motion is no slip
    assert double_support_slip(feet, contact)[0] == pytest.approx(0.004, abs=1e-12)
    assert double_support_slip(feet, np.array([[True] * m, [False] * m])) == (0.0, -1)


def test_integrate_world_pins_the_stance_foot_and_keeps_velocity_in_flight():
    m = 12
    feet = np.zeros((2, m, 3))
    feet[0, :, 0] = -0.01 * np.arange(m)  # the right foot moves back 1 cm per sample under W
    feet[1, :, 1] = 0.2
    contact = np.zeros((2, m), dtype=bool)
    contact[0, :6] = True  # right stance, then flight
    stance, _ = stance_schedule(contact)
    path = integrate_world(feet, np.zeros((2, m)), contact, stance, origin_index=0)
    np.testing.assert_allclose(path.walk_in_world[:, 0], 0.01 * np.arange(m), atol=1e-12)
    np.testing.assert_allclose(path.feet_in_world[0, :6, 0], 0.0, atol=1e-12)
    assert path.contact_start[0, :6].tolist() == [0] * 6 and path.contact_start[0, 6:].tolist() == [-1] * 6


def test_integrate_world_on_forward_walk_samples():
    p = get_preset("forward_walk")
    n = 150
    t = np.arange(2 * n) * (p.period_s / n)
    ft = feet_trajectory(p, t)
    planar = np.concatenate([ft.position_in_walk[..., :2], ft.yaw_in_walk[..., None]], axis=2)
    stance, _ = stance_schedule(ft.contact)
    first = int(np.flatnonzero(ft.contact[0] ^ ft.contact[1])[0])
    path = integrate_world(planar, ft.position_in_walk[..., 2], ft.contact, stance, origin_index=first, first_index=first)
    np.testing.assert_allclose(path.walk_in_world[first], 0.0, atol=1e-15)
    single = ft.contact[0] ^ ft.contact[1]
    for leg in range(2):
        for run in _runs(single & ft.contact[leg]):
            if run[0] < first:
                continue
            pts = path.feet_in_world[leg, run, :2]
            assert np.ptp(pts, axis=0).max() < 1e-12
    np.testing.assert_array_equal(path.feet_in_world[..., 2], ft.position_in_walk[..., 2])


def _runs(mask):
    """Index arrays of the runs of True in a 1-D mask."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(idx) > 1) + 1
    return np.split(idx, cuts)


# --------------------------------------------------------------------------- presets in the world


@pytest.fixture(scope="module")
def march():
    return analyze(get_preset("march_in_place"))


@pytest.fixture(scope="module")
def walk():
    return analyze(get_preset("forward_walk"))


def test_march_in_place_does_not_drift(march):
    p = march.params
    w = march.walk_in_world
    assert np.abs(w[:, 0]).max() < 1e-12
    assert np.abs(w[:, 2]).max() < 1e-12
    # the frame only sways: W_y = const - s_y(t), so the feet stay where they are
    f = p.frequency
    sway = sum(term.amplitude * np.sin(2 * np.pi * term.multiple * f * march.time_s + term.phase) for term in p.y.terms)
    assert np.ptp(w[:, 1] + sway) < 1e-12
    assert np.ptp(march.feet_in_world[..., :2], axis=1).max() < 1e-12
    s = march.summary
    assert abs(s.stride_length_m) < 1e-9 and abs(s.forward_speed_m_s) < 1e-9
    assert abs(s.lateral_speed_m_s) < 1e-9 and abs(s.turn_rate_rad_s) < 1e-9
    assert all(fp.slip_m < 1e-12 for fp in march.footprints)


def test_forward_walk_pins_the_stance_foot(walk):
    single = walk.contact[0] ^ walk.contact[1]
    runs = 0
    for leg in range(2):
        for run in _runs(single & walk.contact[leg]):
            runs += 1
            feet = walk.feet_in_world[leg, run]
            assert np.ptp(feet[:, :2], axis=0).max() < 1e-9, (leg, run[0])
            assert np.ptp(feet[:, 3]) < 1e-12
            assert np.all(feet[:, 2] == 0.0)
    assert runs >= 2
    # each foot stands still on its footprint while it is the only support
    for fp in walk.footprints:
        leg = ("right", "left").index(fp.leg)
        inside = (walk.time_s >= fp.t_on_s - 1e-9) & (walk.time_s < fp.t_off_s - 1e-9) & single
        np.testing.assert_allclose(walk.feet_in_world[leg, inside, 0], fp.x, atol=1e-9)
        np.testing.assert_allclose(walk.feet_in_world[leg, inside, 1], fp.y, atol=1e-9)


def _stride_from_trajectory(p, n=3000):
    """Advance of the walking frame over one cycle by the pinned-foot rule, from the feet
    trajectory alone: each foot holds W from its touchdown until the other foot touches down
    (it is the new foot of the next double support), so W moves by minus that foot's motion."""
    t = np.arange(-n, 2 * n + 1) * (p.period_s / n)
    ft = feet_trajectory(p, t)
    x = ft.position_in_walk[..., 0]
    c = ft.contact
    prev = np.concatenate([np.zeros((2, 1), dtype=bool), c[:, :-1]], axis=1)
    touchdowns = sorted((i, leg) for leg in range(2) for i in np.flatnonzero(c[leg] & ~prev[leg]) if i > 0)
    advance = 0.0
    for (i0, leg), (i1, _) in zip(touchdowns, touchdowns[1:]):
        if n <= i0 < 2 * n:  # holds that start within one cycle
            advance -= x[leg, i1] - x[leg, i0]
    return advance


def test_forward_walk_speed_is_stride_over_period(walk):
    s = walk.summary
    p = walk.params
    # the pinned-foot rule with the touchdowns sampled finely converges on the exact advance
    # (feet pinned at their exact touchdown instants), at one sample's motion per step
    errors = [abs(_stride_from_trajectory(p, n) - s.stride_length_m) for n in (1500, 15000)]
    assert errors[1] < 2e-4 and errors[1] < errors[0] / 5
    assert analyze(p, options=AnalysisOptions(sample_rate_hz=1000)).summary.stride_length_m == pytest.approx(
        s.stride_length_m, abs=1e-12)  # and the advance does not depend on the rate
    assert s.forward_speed_m_s == pytest.approx(s.stride_length_m / p.period_s, rel=1e-9)
    assert abs(s.lateral_speed_m_s) < 1e-6 and abs(s.turn_rate_rad_s) < 1e-9
    # consecutive footprints of one foot are a stride apart, along x
    for leg in ("right", "left"):
        fps = [f for f in walk.footprints if f.leg == leg]
        for a, b in zip(fps, fps[1:]):
            assert b.x - a.x == pytest.approx(s.stride_length_m, abs=1e-3)
            assert b.y == pytest.approx(a.y, abs=1e-9)
    # the walking frame makes progress monotonically (never walks backwards)
    assert np.all(np.diff(walk.walk_in_world[:, 0]) > -1e-9)


def test_result_stance_is_the_older_foot(walk):
    c = walk.contact
    n = c.shape[1]
    cc = np.concatenate([c, c], axis=1)  # one cycle of history by periodicity
    prev = np.concatenate([cc[:, -1:], cc[:, :-1]], axis=1)
    last_td = np.full((2, 2 * n), -10 ** 9)
    for leg in range(2):
        cur = -10 ** 9
        for i in range(2 * n):
            if cc[leg, i] and not prev[leg, i]:
                cur = i
            last_td[leg, i] = cur
    for i in range(n):
        j = n + i
        if c[0, i] and c[1, i]:
            expected = 0 if last_td[0, j] <= last_td[1, j] else 1
        elif c[0, i] or c[1, i]:
            expected = 0 if c[0, i] else 1
        else:
            expected = -1
        assert walk.stance[i] == expected, i
    both = c[0] & c[1]
    assert set(walk.stance[both].tolist()) == {0, 1}  # both feet take their turn as the older one


def _claimed(name, unit):
    """The "about X <unit>" figure of a preset's description."""
    m = re.search(r"about (\d+(?:\.\d+)?) " + re.escape(unit), PRESET_DESCRIPTIONS[name])
    assert m, PRESET_DESCRIPTIONS[name]
    return float(m.group(1))


def test_progress_matches_the_preset_descriptions(walk):
    fw = walk.summary
    assert fw.forward_speed_m_s == pytest.approx(_claimed("forward_walk", "m/s"), rel=0.1)
    turn = analyze(get_preset("turn_left")).summary
    assert turn.turn_rate_rad_s > 0  # to the left
    assert turn.turn_rate_rad_s == pytest.approx(_claimed("turn_left", "rad/s"), rel=0.1)
    side = analyze(get_preset("side_step_left")).summary
    assert side.lateral_speed_m_s > 0  # to the left
    assert side.lateral_speed_m_s == pytest.approx(_claimed("side_step_left", "m/s"), rel=0.1)
    assert abs(side.forward_speed_m_s) < 1e-9 and abs(side.turn_rate_rad_s) < 1e-9


def _plan(p):
    return walk_plan(p, contact_schedule(p))


@pytest.mark.parametrize("name, shift", [("forward_walk", 0), ("forward_walk", 40), ("turn_left", 23),
                                         ("side_step_left", 70), ("han_figs_4_9_to_4_11", 11)])
def test_the_walking_frame_law_is_the_limit_of_the_sample_by_sample_integration(name, shift):
    """The law in time (gait/world.py) against the numpy loop of references.integrate_world
    (feet pinned at the first sample down, the hand-over by sample counts), run over three
    cycles from a single support: it converges on the law as one sample's motion, O(dt)."""
    p = get_preset(name)
    plan = _plan(p)
    errors = []
    for n in (1500, 15000):
        dt = p.period_s / n
        ext = (np.arange(-n, 2 * n) + shift) * dt
        fe = feet_trajectory(p, ext)
        pe = np.concatenate([fe.position_in_walk[..., :2], fe.yaw_in_walk[..., None]], axis=2)
        stance, _ = stance_schedule(fe.contact)
        single = fe.contact[0] ^ fe.contact[1]
        origin = n - shift  # the sample at t = 0
        first = int(np.flatnonzero(single[:origin + 1])[-1])  # a single support at or before it
        path = integrate_world(pe, fe.position_in_walk[..., 2], fe.contact, stance, origin_index=origin,
                               first_index=first)
        inner = slice(n, 2 * n)
        law = plan.walk_at(ext[inner])
        errors.append(float(np.abs(path.walk_in_world[inner] - law).max()))
        np.testing.assert_array_equal(plan.stance_at(ext[inner])[single[inner]], stance[inner][single[inner]])
    assert errors[1] < 1e-4 and (errors[1] < errors[0] / 5 or errors[1] < 1e-5), errors
    np.testing.assert_allclose(plan.walk_at(np.zeros(1)), 0.0, atol=1e-12)  # the identity at t = 0


@pytest.mark.parametrize("name", sorted(PRESET_DESCRIPTIONS))
def test_the_walking_frame_is_continuous_at_every_contact_change_and_repeats_by_the_cycle_motion(name):
    p = get_preset(name)
    plan = _plan(p)
    period = p.period_s
    for t, _, _ in contact_schedule(p).events():
        for t_ev in (t, t + period, t - period):
            around = plan.walk_at(np.array([t_ev - 1e-9, t_ev + 1e-9]))
            assert np.abs(around[1] - around[0]).max() < 1e-8, (name, t_ev)
            # each side's law continued to the instant itself gives the same pose
            ph = plan.phase_of(np.array([t_ev - 1e-6, t_ev + 1e-6]))[0]
            both = plan.walk_at(np.array([t_ev, t_ev]), phase=ph)
            assert np.abs(both[1] - both[0]).max() < 1e-12, (name, t_ev)
    t = np.linspace(-0.3, 0.9, 37) * period
    d = plan.displacement
    np.testing.assert_allclose(plan.walk_at(t + period), planar_compose(d, plan.walk_at(t)), atol=1e-12)
    np.testing.assert_allclose(plan.walk_at(t - 2 * period),
                               planar_compose(planar_inverse(d), planar_compose(planar_inverse(d), plan.walk_at(t))),
                               atol=1e-12)


def test_in_flight_the_walking_frame_keeps_its_lift_off_velocity():
    doc = get_preset("forward_walk").model_dump(mode="json")
    doc["z_ground_offset"] = 0.007  # a ground further down: flights between the contacts
    p = coerce_params(doc)
    sched = contact_schedule(p)
    flight = np.flatnonzero(~sched.down.any(axis=1))
    assert flight.size
    plan = _plan(p)
    t0, t1 = sched.start_s[flight[0]], sched.end_s[flight[0]]
    t = np.linspace(t0, t1, 9)[1:-1]
    w = plan.walk_at(t)
    np.testing.assert_allclose(np.diff(w, 2, axis=0), 0.0, atol=1e-12)  # constant velocity
    h = 1e-6
    before = plan.walk_at(np.array([t0 - 2 * h, t0 - h]))
    np.testing.assert_allclose((w[1] - w[0]) / (t[1] - t[0]), (before[1] - before[0]) / h, rtol=1e-4, atol=1e-9)
    assert plan.stance_at(t).tolist() == [-1] * t.size


def test_a_sliding_double_support_hands_over_by_a_smoothstep_in_time():
    """han_figs_4_9_to_4_11: from the constraint of the foot that carried before to that of the
    foot that carries after, S(u) = u^2 (3 - 2 u) with u the fraction of the double support."""
    p = get_preset("han_figs_4_9_to_4_11")
    plan = _plan(p)
    i = next(i for i in range(len(plan.start_s)) if plan.down[i].all() and plan.start_s[i] > 0)
    t0, t1 = plan.start_s[i], plan.end_s[i]
    old, new = plan.carrier[i], plan.heir[i]
    assert old != new
    t = np.linspace(t0, t1, 11)
    ft = feet_trajectory(p, t)
    feet = np.concatenate([ft.position_in_walk[..., :2], ft.yaw_in_walk[..., None]], axis=2)
    w_old = planar_compose(plan.pins[i, old], planar_inverse(feet[old]))
    w_new = planar_compose(plan.pins[i, new], planar_inverse(feet[new]))
    u = (t - t0) / (t1 - t0)
    s_ = u * u * (3 - 2 * u)
    np.testing.assert_allclose(plan.walk_at(t), w_old + s_[:, None] * (w_new - w_old), atol=1e-12)
    assert np.abs(w_new - w_old).max() > 5e-3  # they really differ: the feet slide
    # each foot is pinned where it touched down: the new one at the double support's start
    at = feet_trajectory(p, np.array([t0]))
    start = np.concatenate([at.position_in_walk[new, :, :2], at.yaw_in_walk[new, :, None]], axis=1)[0]
    np.testing.assert_allclose(plan.pins[i, new], planar_compose(plan.walk_at(np.array([t0]))[0], start), atol=1e-12)
