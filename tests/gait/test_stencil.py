"""Margins that do not depend on the sample rate: the contact-law stencil against the analysis's
own window differences, its one-sided limits at a contact change, the minima between samples,
and every preset at 50, 100 and 1000 Hz."""

import math

import numpy as np
import pytest

from gaitdeck.gait.analysis import analyze, parabola_vertex, robot_model
from gaitdeck.gait.analysis_options import AnalysisOptions
from gaitdeck.gait.contact_events import contact_schedule
from gaitdeck.gait.presets import all_presets, get_preset
from gaitdeck.gait.stencil import stencil_states
from gaitdeck.gait.world import walk_plan
from gaitdeck.kinematics.profile import default_profile

PROFILE = default_profile()


def _at(hz: float, name: str):
    return analyze(get_preset(name), PROFILE, AnalysisOptions(sample_rate_hz=hz))


@pytest.mark.parametrize("name", ["forward_walk", "han_figs_4_9_to_4_11"])
def test_away_from_contact_changes_the_stencil_is_the_window_difference(name):
    # in single and double support (the hand-over of a sliding double support included): both
    # follow the walking frame's one law of gait/world.py
    r = _at(100, name)
    p = r.params
    changes = np.array([t for t, _, _ in contact_schedule(p).events()])
    far = [i for i in range(0, r.time_s.size, 3) if r.contact[:, i].any()
           and np.min(np.abs((r.time_s[i] - changes + p.period_s / 2) % p.period_s - p.period_s / 2)) > 0.03]
    assert len(far) > 10 and any(r.contact[:, i].all() for i in far)
    plan = walk_plan(p, contact_schedule(p))
    st = stencil_states(PROFILE, robot_model(PROFILE), plan, r.time_s[far], plan.phase_of(r.time_s[far])[0],
                        r.summary.derivative_step_s)
    np.testing.assert_allclose(st.com, r.com[far], atol=1e-9)
    np.testing.assert_allclose(st.com_acc, r.com_acceleration[far], atol=1e-6)
    np.testing.assert_allclose(st.dq, r.joint_velocities[:, far], atol=1e-6)
    np.testing.assert_allclose(st.zmp_multimass, r.zmp_multimass[far], atol=1e-8)
    np.testing.assert_allclose(st.zmp_exact, r.zmp_exact[far], atol=1e-8)


def test_at_a_lift_off_the_margin_is_the_limit_from_inside_the_single_support():
    # the stencil at the exact lift-off instant, under the single-support law, against a
    # quadratic through the 1000 Hz samples of that single support that no difference straddles
    name = "forward_walk"
    r = _at(1000, name)
    sched = contact_schedule(r.params)
    single = next(i for i in range(len(sched.start_s)) if sched.down[i].sum() == 1 and sched.start_s[i] > 0)
    t0 = sched.start_s[single]  # a lift-off: the double support before it ends there
    inside = np.flatnonzero((r.time_s > t0 + 0.012) & (r.time_s < t0 + 0.03))
    limit = np.polyval(np.polyfit(r.time_s[inside] - t0, r.margin_lipm[inside], 2), 0.0)
    ends = r.phase_end_margins[1][np.abs(r.phase_end_s - t0) < 1e-9]  # the double support's end, the single's start
    assert ends.size == 2 and np.min(np.abs(ends - limit)) < 2e-4, (ends, limit)


@pytest.mark.parametrize("name", sorted(all_presets()))
def test_the_minimum_margins_and_the_verdict_do_not_depend_on_the_sample_rate(name):
    summaries = [_at(hz, name).summary for hz in (50, 100, 1000)]
    for field in ("min_zmp_margin_m", "min_zmp_margin_lipm_m", "min_zmp_margin_exact_m"):
        values = [getattr(s, field) for s in summaries]
        assert max(values) - min(values) <= 0.5e-3, (field, values)
    assert len({(s.stable, s.feasible, s.ok) for s in summaries}) == 1


def test_sliding_feet_hand_over_in_time_so_their_double_support_does_not_depend_on_the_rate():
    # han_figs_4_9_to_4_11's feet slide 16 mm against each other in double support: its margins
    # there follow the hand-over's law, the same at every rate (within the grids' common instants)
    results = {hz: _at(hz, "han_figs_4_9_to_4_11") for hz in (100, 1000)}
    assert results[100].summary.max_double_support_slip_m > 5e-3
    fine = results[1000]
    both = results[100].contact.all(axis=0)
    assert both.sum() > 20
    common = np.flatnonzero(both)
    for field in ("margin_multimass", "margin_lipm", "margin_exact", "com_acceleration"):
        np.testing.assert_allclose(getattr(results[100], field)[common], getattr(fine, field)[10 * common],
                                   atol=1e-9, err_msg=field)
    for r in results.values():
        np.testing.assert_allclose(r.phase_end_s, results[100].phase_end_s, atol=1e-12)
        np.testing.assert_allclose(r.phase_end_margins, results[100].phase_end_margins, atol=1e-9)


def test_a_minimum_between_samples_is_found_where_it_is():
    # at 50 Hz han_figs_4_9_to_4_11's lowest margin falls between samples, in its double support:
    # the refined minimum is the 1000 Hz grid's (a parabola through its lowest samples) to 0.1 mm
    coarse, fine = _at(50, "han_figs_4_9_to_4_11"), _at(1000, "han_figs_4_9_to_4_11")
    for field, margin in (("min_zmp_margin_m", "margin_multimass"), ("min_zmp_margin_lipm_m", "margin_lipm")):
        grid = getattr(coarse, margin)
        assert grid.min() - getattr(coarse.summary, field) > 1e-3  # the 50 Hz samples miss it by > 1 mm
        f = getattr(fine, margin)
        i = int(np.argmin(f))
        t = fine.time_s[i - 1:i + 2]
        vertex = parabola_vertex(t[None], f[i - 1:i + 2][None])[0]
        best = np.polyval(np.polyfit(t - vertex, f[i - 1:i + 2], 2), 0.0)
        assert getattr(coarse.summary, field) == pytest.approx(best, abs=1e-4), field
    assert coarse.minimum_s.size and coarse.minimum_margins.shape == (3, coarse.minimum_s.size)


def test_the_parabola_vertex():
    t = np.array([[0.0, 1.0, 3.0], [0.0, 1.0, 2.0]])
    f = np.stack([(t[0] - 1.7) ** 2 * 2 + 5, 3 * t[1]])  # a parabola; a line (no vertex: the middle)
    np.testing.assert_allclose(parabola_vertex(t, f), [1.7, 1.0], atol=1e-12)


def test_a_z_phase_of_plus_or_minus_pi_gives_the_same_analysis():
    doc = get_preset("forward_walk").model_dump(mode="json")
    results = []
    for phase in (math.pi, -math.pi):
        doc["z"]["terms"][0]["phase"] = phase
        results.append(analyze(doc, PROFILE))
    a, b = (r.summary.to_dict() for r in results)

    def same(x, y, key):
        if isinstance(x, dict):
            assert x.keys() == y.keys(), key
            for k in x:
                same(x[k], y[k], f"{key}.{k}")
        elif isinstance(x, float):
            assert x == pytest.approx(y, abs=1e-9), key
        else:
            assert x == y, key

    for key in a:
        same(a[key], b[key], key)
    np.testing.assert_array_equal(results[0].contact, results[1].contact)
