"""The exact contact schedule: against the closed-form roots of one sine, against a dense
sampling of the z sums, and the same for every sample rate and for a z phase of +pi or -pi."""

import math

import numpy as np
import pytest

from gaitdeck.gait.analysis import analyze
from gaitdeck.gait.analysis_options import AnalysisOptions
from gaitdeck.gait.contact_events import EVENT_TOLERANCE_S, contact_schedule, lift_polynomial
from gaitdeck.gait.params import GaitParams
from gaitdeck.gait.presets import all_presets, get_preset
from gaitdeck.gait.trajectory import CONTACT_TOLERANCE_M, feet_trajectory


def _with_z(base: GaitParams, terms, offset: float, legs: str = "anti_phase") -> GaitParams:
    doc = base.model_dump(mode="json")
    doc["z"] = {"legs": legs, "terms": [{"amplitude": a, "multiple": m, "phase": p} for a, m, p in terms]}
    doc["z_ground_offset"] = offset
    return GaitParams.model_validate(doc)


def _dense_schedule(params: GaitParams, n: int = 400_000):
    """(fractions of both down and of none down, each foot's change instants [s]) by sampling."""
    t = (np.arange(n) + 0.5) * params.period_s / n
    c = feet_trajectory(params, t).contact
    changes = [t[np.flatnonzero(c[leg] != np.roll(c[leg], 1))] for leg in (0, 1)]
    return (c[0] & c[1]).mean(), (~(c[0] | c[1])).mean(), changes


def test_one_sine_gives_the_closed_form_instants():
    # right lift A sin(theta + phi) + g: down while it is <= tol, so it lifts off where
    # theta + phi = asin((tol - g) / A) and lands where theta + phi = pi - asin((tol - g) / A)
    A, phi, g = 0.03, 0.4, -0.006  # a negative offset: each foot up under half the cycle
    p = _with_z(get_preset("march_in_place"), [(A, 1, phi)], g)
    s = contact_schedule(p)
    r = math.asin((CONTACT_TOLERANCE_M - g) / A)
    T = p.period_s
    lift_off = (r - phi) % (2 * math.pi) * T / (2 * math.pi)
    touchdown = (math.pi - r - phi) % (2 * math.pi) * T / (2 * math.pi)
    events = {(leg, kind): t for t, leg, kind in s.events()}
    assert events[("right", "lift_off")] == pytest.approx(lift_off, abs=1e-12)
    assert events[("right", "touchdown")] == pytest.approx(touchdown, abs=1e-12)
    # the left foot: half a cycle later (anti-phase, odd multiple)
    assert events[("left", "lift_off")] == pytest.approx((lift_off + T / 2) % T, abs=1e-12)
    airborne = (touchdown - lift_off) % T / T  # each foot is up this share of the cycle
    assert s.double_support_fraction == pytest.approx(1 - 2 * airborne, abs=1e-12)
    assert s.flight_fraction == 0.0 and s.support_exchange == "double_support"


def test_the_polynomial_is_the_lift():
    p = get_preset("han_figs_4_9_to_4_11")
    t = np.linspace(0, p.period_s, 101)
    raw = feet_trajectory(p, t).raw_lift
    theta = 2 * np.pi * p.frequency * t
    for leg in (0, 1):
        c, a, b = lift_polynomial(p, leg)
        m = np.arange(1, a.size + 1)
        g = c + np.sin(np.outer(theta, m)) @ a + np.cos(np.outer(theta, m)) @ b
        np.testing.assert_allclose(g, raw[leg] - CONTACT_TOLERANCE_M, atol=1e-15)


@pytest.mark.parametrize("name", sorted(all_presets()))
def test_every_preset_agrees_with_a_dense_sampling(name):
    p = get_preset(name)
    s = contact_schedule(p)
    both, none, changes = _dense_schedule(p)
    step = p.period_s / 400_000
    assert s.double_support_fraction == pytest.approx(both, abs=4 / 400_000)
    assert s.flight_fraction == pytest.approx(none, abs=4 / 400_000)
    for leg, leg_name in enumerate(("right", "left")):
        exact = sorted(t for t, lg, _ in s.events() if lg == leg_name)
        assert len(exact) == len(changes[leg])
        np.testing.assert_allclose(exact, changes[leg], atol=step)


def test_a_contact_shorter_than_any_sample_is_found():
    # a lift whose lowest point A sin + g only just reaches the ground (1e-7 m below the
    # tolerance): each foot is down ~1.5 ms of a 1.5 s cycle, which a 100 Hz analysis never sees
    A = 0.02
    p = _with_z(get_preset("march_in_place"), [(A, 1, 0.0)], A + CONTACT_TOLERANCE_M - 1e-7)
    s = contact_schedule(p)
    downs = s.duration_s[s.down[:, 0]]
    expected = 2 * math.sqrt(2 * 1e-7 / A) * p.period_s / (2 * math.pi)  # A (1 - cos d) = 1e-7
    assert downs.size == 1 and downs[0] == pytest.approx(expected, rel=1e-3)
    assert s.support_exchange == "flight"
    r = analyze(p)  # the grid never sees that foot down: analysed, and failed for its flight
    assert not r.contact.all(axis=0).any() and not r.summary.stable
    assert any(w.code == "no_support" for w in r.warnings)


def test_a_phase_of_plus_or_minus_pi_is_one_schedule():
    base = get_preset("march_in_place")
    a = contact_schedule(_with_z(base, [(0.02, 1, math.pi)], 0.0))
    b = contact_schedule(_with_z(base, [(0.02, 1, -math.pi)], 0.0))
    np.testing.assert_allclose(a.start_s, b.start_s, atol=EVENT_TOLERANCE_S / 10)
    np.testing.assert_array_equal(a.down, b.down)
    # in exact arithmetic one foot lands as the other lifts: one instant, not a flight of 1e-16 s
    assert a.support_exchange == b.support_exchange == "instant"
    assert a.flight_fraction == b.flight_fraction == 0.0


def test_standing_is_one_piece_with_both_feet_down():
    s = contact_schedule(_with_z(get_preset("march_in_place"), [(0.0, 1, 0.0)], -0.001))
    assert s.down.tolist() == [[True, True]] and s.double_support_fraction == 1.0
    assert s.support_exchange == "none" and s.events() == []


def test_a_flight_is_told_apart_from_an_instant_exchange():
    base = get_preset("march_in_place")
    s = contact_schedule(_with_z(base, [(0.02, 1, 0.0)], 0.004))  # both feet up around each hand-over
    assert s.support_exchange == "flight" and s.flight_fraction > 0
    assert [how for _, how in s.exchanges()] == ["flight", "flight"]


@pytest.mark.parametrize("name", sorted(all_presets()))
def test_the_summary_fractions_do_not_depend_on_the_sample_rate(name):
    p = get_preset(name)
    summaries = [analyze(p, options=AnalysisOptions(sample_rate_hz=hz)).summary for hz in (50, 100, 1000)]
    for field in ("double_support_fraction", "flight_fraction", "support_exchange"):
        assert len({getattr(s, field) for s in summaries}) == 1, field


def test_no_double_support_is_said_in_the_verdict():
    p = _with_z(get_preset("march_in_place"), [(0.02, 1, 0.0)], 0.0)  # the feet swap at one instant
    r = analyze(p)
    assert r.summary.support_exchange == "instant"
    w = next(w for w in r.warnings if w.code == "no_double_support")
    assert w.severity == "warning" and "not the judge" in w.message
    assert w.time_s == pytest.approx(0.0, abs=1e-9) or w.time_s == pytest.approx(p.period_s / 2, abs=1e-9)


def test_a_flight_between_two_samples_still_fails_the_support_check():
    base = get_preset("march_in_place")
    # both feet up for 2 ms around each hand-over, centred half a 100 Hz sample after it
    A, T = 0.02, base.period_s
    g = A * math.sin(2 * math.pi * 0.001 / T)
    p = _with_z(base, [(A, 1, -math.pi / 150)], g)
    r = analyze(p, options=AnalysisOptions(sample_rate_hz=100))
    assert r.time_s.size == 150 and not (~(r.contact[0] | r.contact[1])).any()  # no sample sees it
    assert r.summary.flight_fraction == pytest.approx(2 * 0.002 / T, rel=1e-3)
    assert not r.summary.stable and any(w.code == "no_support" for w in r.warnings)


@pytest.mark.parametrize("amplitude", [5e-324, 1e-300, 1e-17])
def test_a_vanishing_top_harmonic_leaves_the_schedule_as_it_is(amplitude):
    # its leading coefficient once overflowed the companion matrix into NaN (a 500 in the API)
    base = get_preset("forward_walk").model_dump(mode="json")
    doc = get_preset("forward_walk").model_dump(mode="json")
    doc["z"]["terms"].append({"amplitude": amplitude, "multiple": 5, "phase": 0.3})
    a, b = contact_schedule(GaitParams.model_validate(base)), contact_schedule(GaitParams.model_validate(doc))
    np.testing.assert_allclose(b.start_s, a.start_s, atol=1e-12)
    np.testing.assert_array_equal(b.down, a.down)
    assert analyze(doc).summary.ok == analyze(base).summary.ok
