"""Feet trajectories (gait/trajectory.py), checked against a term-by-term evaluation of
Eq. 4.7 with harmonics written here: the left foot of an anti-phase term is evaluated half
a cycle later in time (not through the implementation's phase shortcut)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitdeck.gait.params import AXES, GaitParams
from gaitdeck.gait.presets import all_presets, get_preset
from gaitdeck.gait.trajectory import FOOT_SIDE, LEGS, cycle_times, feet_trajectory

from .references import axis_sum


def reference_axis(params: GaitParams, axis: str, t: np.ndarray) -> np.ndarray:
    """(2, N) right / left sums of one axis, one term at a time."""
    spec = params.axis(axis)
    f = params.frequency
    half = 0.5 / f
    out = np.zeros((2, len(t)))
    for term in spec.terms:
        relation = term.legs or spec.legs
        w = 2 * math.pi * term.multiple * f
        out[0] += term.amplitude * np.sin(w * t + term.phase)
        t_left = t + half if relation == "anti_phase" else t
        out[1] += term.amplitude * np.sin(w * t_left + term.phase)
    return out


def random_params(rng, legs=None) -> GaitParams:
    bound = {"x": 0.06, "y": 0.05, "z": 0.03, "yaw": 0.2}
    doc = {"frequency": float(rng.uniform(0.3, 1.8)), "stance_width": float(rng.uniform(0.1, 0.3)),
           "hip_height": 0.6, "x_offset": float(rng.uniform(-0.05, 0.05)),
           "z_ground_offset": float(rng.uniform(-0.02, 0.02))}
    for axis in AXES:
        k = int(rng.integers(1 if axis == "z" else 0, 5))
        terms = []
        for _ in range(k):
            term = {"amplitude": float(rng.uniform(-bound[axis], bound[axis])), "multiple": int(rng.integers(1, 9)),
                    "phase": float(rng.uniform(-math.pi, math.pi))}
            if rng.random() < 0.3:
                term["legs"] = str(rng.choice(["in_phase", "anti_phase"]))
            terms.append(term)
        doc[axis] = {"legs": legs or str(rng.choice(["in_phase", "anti_phase"])), "terms": terms}
    return GaitParams.model_validate(doc)


def _gaits():
    rng = np.random.default_rng(20120604)
    return list(all_presets().values()) + [random_params(rng) for _ in range(12)]


GAITS = _gaits()


def test_leg_order_and_sides():
    assert LEGS == ("right", "left")
    assert FOOT_SIDE.tolist() == [-1.0, 1.0]


@pytest.mark.parametrize("i", range(len(GAITS)))
def test_matches_reference_evaluation(i):
    p = GAITS[i]
    t = np.linspace(-1.3, 2.7, 401)
    ft = feet_trajectory(p, t)
    ref = {a: reference_axis(p, a, t) for a in AXES}
    for a in AXES:
        np.testing.assert_allclose(axis_sum(p, a, t), ref[a], atol=1e-12)
    np.testing.assert_allclose(ft.position_in_walk[..., 0], ref["x"] + p.x_offset, atol=1e-12)
    side = np.array([-p.stance_width / 2, p.stance_width / 2])[:, None]
    np.testing.assert_allclose(ft.position_in_walk[..., 1], ref["y"] + side, atol=1e-12)
    np.testing.assert_allclose(ft.yaw_in_walk, ref["yaw"], atol=1e-12)
    raw = ref["z"] + p.z_ground_offset
    np.testing.assert_allclose(ft.raw_lift, raw, atol=1e-12)
    # lift: clipped at the ground, never below it; contact exactly where the raw sum is <= 0
    lift = ft.position_in_walk[..., 2]
    assert np.all(lift >= 0.0)
    np.testing.assert_allclose(lift, np.maximum(raw, 0.0), atol=1e-12)
    assert np.array_equal(ft.contact, ft.raw_lift <= 0.0)
    assert np.array_equal(lift == 0.0, ft.contact)
    clear = np.abs(raw) > 1e-9
    assert np.array_equal(ft.contact[clear], (raw <= 0.0)[clear])
    assert ft.time_s.shape == t.shape and ft.contact.dtype == bool
    assert ft.position_in_walk.shape == (2, len(t), 3) and ft.yaw_in_walk.shape == (2, len(t))


@pytest.mark.parametrize("i", range(len(GAITS)))
def test_periodic(i):
    p = GAITS[i]
    t = np.linspace(0.0, p.period_s, 97)
    a, b, c = (feet_trajectory(p, t + k * p.period_s) for k in (0, 1, -3))
    for other in (b, c):
        np.testing.assert_allclose(other.position_in_walk, a.position_in_walk, atol=1e-11)
        np.testing.assert_allclose(other.yaw_in_walk, a.yaw_in_walk, atol=1e-11)
        np.testing.assert_allclose(other.raw_lift, a.raw_lift, atol=1e-11)
    # the first and the last-plus-one sample of a sampled cycle coincide
    times, dt = cycle_times(p, 100.0)
    ends = feet_trajectory(p, np.array([times[0], times[-1] + dt]))
    np.testing.assert_allclose(ends.position_in_walk[:, 0], ends.position_in_walk[:, 1], atol=1e-12)


@pytest.mark.parametrize("name", ["march_in_place", "forward_walk", "turn_left", "han_figs_4_9_to_4_11"])
def test_anti_phase_axes_left_is_right_half_a_cycle_later(name):
    p = get_preset(name)
    t = np.linspace(0.0, p.period_s, 151)
    now = feet_trajectory(p, t)
    later = feet_trajectory(p, t + p.period_s / 2)
    for a in AXES:
        spec = p.axis(a)
        assert all(term.legs is None for term in spec.terms)
        if spec.legs == "anti_phase":
            if a == "yaw":
                np.testing.assert_allclose(now.yaw_in_walk[1], later.yaw_in_walk[0], atol=1e-12)
            elif a == "z":
                np.testing.assert_allclose(now.raw_lift[1], later.raw_lift[0], atol=1e-12)
                np.testing.assert_allclose(now.position_in_walk[1, :, 2], later.position_in_walk[0, :, 2], atol=1e-12)
                assert np.array_equal(now.contact[1], later.contact[0])
            else:
                np.testing.assert_allclose(now.position_in_walk[1, :, 0], later.position_in_walk[0, :, 0], atol=1e-12)
        else:  # in phase: both feet follow the same curve at the same time (y: about their rest offsets)
            s = axis_sum(p, a, t)
            np.testing.assert_allclose(s[1], s[0], atol=1e-15)
            if a == "y":
                y = now.position_in_walk[..., 1]
                np.testing.assert_allclose(y[1] - y[0], p.stance_width, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(amp=st.floats(-0.1, 0.1), mult=st.integers(1, 8), phase=st.floats(-6.28, 6.28),
       t=st.floats(-5.0, 5.0), f=st.floats(0.2, 2.0))
def test_single_term_anti_phase_property(amp, mult, phase, t, f):
    doc = {"frequency": f, "stance_width": 0.2, "hip_height": 0.6,
           "x": {"legs": "anti_phase", "terms": [{"amplitude": amp, "multiple": mult, "phase": phase}]},
           "y": {"legs": "in_phase", "terms": []}, "yaw": {"legs": "anti_phase", "terms": []},
           "z": {"legs": "anti_phase", "terms": [{"amplitude": 0.0, "multiple": 1, "phase": 0.0}]}}
    p = GaitParams.model_validate(doc)
    s = axis_sum(p, "x", np.array([t, t + 0.5 / f]))
    assert s[1, 0] == pytest.approx(s[0, 1], abs=1e-12)
    assert s[0, 0] == pytest.approx(amp * math.sin(2 * math.pi * mult * f * t + phase), abs=1e-12)
    if mult % 2 == 0:  # even multiples move both feet together (the 2x / 4x harmonics)
        assert s[1, 0] == pytest.approx(s[0, 0], abs=1e-12)


def _override_params(axis_legs, term_legs):
    return GaitParams.model_validate({
        "frequency": 0.8, "stance_width": 0.2, "hip_height": 0.6,
        "x": {"legs": "anti_phase", "terms": []}, "yaw": {"legs": "anti_phase", "terms": []},
        "y": {"legs": axis_legs, "terms": [
            {"amplitude": 0.06, "multiple": 1, "phase": 0.4},
            {"amplitude": 0.02, "multiple": 1, "phase": -1.0, "legs": term_legs},
            {"amplitude": 0.01, "multiple": 3, "phase": 2.0, "legs": term_legs},
        ]},
        "z": {"legs": "anti_phase", "terms": [{"amplitude": 0.02, "multiple": 1, "phase": 0.0}]},
    })


@pytest.mark.parametrize("axis_legs, term_legs", [("in_phase", "anti_phase"), ("anti_phase", "in_phase")])
def test_per_term_leg_override(axis_legs, term_legs):
    p = _override_params(axis_legs, term_legs)
    f = p.frequency
    t = np.linspace(0, 2.5, 301)
    s = axis_sum(p, "y", t)
    w = 2 * math.pi * f
    main = 0.06 * np.sin(w * t + 0.4)
    main_left = 0.06 * np.sin(w * (t + 0.5 / f) + 0.4) if axis_legs == "anti_phase" else main

    def extra(tt):
        return 0.02 * np.sin(w * tt - 1.0) + 0.01 * np.sin(3 * w * tt + 2.0)

    extra_left = extra(t + 0.5 / f) if term_legs == "anti_phase" else extra(t)
    np.testing.assert_allclose(s[0], main + extra(t), atol=1e-12)
    np.testing.assert_allclose(s[1], main_left + extra_left, atol=1e-12)
    # the override really changes the result compared with following the axis
    plain = _override_params(axis_legs, axis_legs)
    assert np.abs(axis_sum(plain, "y", t)[1] - s[1]).max() > 0.01
    np.testing.assert_allclose(axis_sum(plain, "y", t)[0], s[0], atol=1e-15)
    # and feet_trajectory uses the same sums
    ft = feet_trajectory(p, t)
    np.testing.assert_allclose(ft.position_in_walk[..., 1], s + np.array([[-0.1], [0.1]]), atol=1e-12)


def test_empty_axis_is_zero():
    p = get_preset("march_in_place")
    t = np.linspace(0, 3, 50)
    assert np.array_equal(axis_sum(p, "x", t), np.zeros((2, 50)))
    ft = feet_trajectory(p, t)
    np.testing.assert_array_equal(ft.position_in_walk[..., 0], np.full((2, 50), p.x_offset))
    np.testing.assert_array_equal(ft.yaw_in_walk, np.zeros((2, 50)))


@pytest.mark.parametrize("frequency, rate, cycles", [(0.666667, 100.0, 1), (0.666667, 100.0, 3), (1.3, 250.0, 2),
                                                     (2.0, 10.0, 1), (0.2, 20000.0, 1), (0.73, 333.0, 1)])
def test_cycle_times_exact_period(frequency, rate, cycles):
    p = get_preset("forward_walk").model_copy(update={"frequency": frequency})
    period = 1.0 / frequency
    times, dt = cycle_times(p, rate, cycles)
    n = max(8, round(period * rate))
    assert len(times) == n * cycles
    assert dt == pytest.approx(period / n, rel=1e-15)
    assert n * dt == pytest.approx(period, rel=1e-14)
    assert times[0] == 0.0
    np.testing.assert_allclose(np.diff(times), dt, rtol=1e-9)
    for k in range(1, cycles):
        assert times[k * n] == pytest.approx(k * period, rel=1e-13)
    assert times[-1] + dt == pytest.approx(cycles * period, rel=1e-13)


def test_cycle_times_minimum_samples():
    p = get_preset("forward_walk").model_copy(update={"frequency": 2.0})
    times, dt = cycle_times(p, 10.0)
    assert len(times) == 8 and dt == pytest.approx(0.5 / 8)


def test_a_z_phase_of_plus_or_minus_pi_is_one_contact_schedule():
    """sin(+pi) and sin(-pi) are +-1.2e-16, not 0: without a tolerance one foot or the other
    is down at t = 0 for the same gait."""
    def with_z_phase(phase):  # one z term, no ground offset: the lift is 0 at t = 0 on both sides
        doc = get_preset("march_in_place").model_dump(mode="json")
        doc["z"]["terms"] = [{"amplitude": 0.02, "multiple": 1, "phase": phase}]
        doc["z_ground_offset"] = 0.0
        return GaitParams.model_validate(doc)

    t = cycle_times(with_z_phase(math.pi), 100.0)[0]
    plus, minus = feet_trajectory(with_z_phase(math.pi), t), feet_trajectory(with_z_phase(-math.pi), t)
    assert np.array_equal(plus.contact, minus.contact)
    np.testing.assert_allclose(plus.position_in_walk, minus.position_in_walk, rtol=0, atol=1e-12)
    assert plus.contact[:, 0].all()  # at t = 0 the lift is 0 (to 1e-16) on both sides
