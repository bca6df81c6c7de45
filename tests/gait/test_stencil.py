"""Margins that do not depend on the sample rate: the contact-law stencil against the analysis's
own window differences, its one-sided limits at a contact change, and every preset at 50, 100
and 1000 Hz."""

import math

import numpy as np
import pytest

from gaitdeck.gait.analysis import analyze, robot_model
from gaitdeck.gait.analysis_options import AnalysisOptions
from gaitdeck.gait.contact_events import contact_schedule
from gaitdeck.gait.presets import all_presets, get_preset
from gaitdeck.gait.stencil import compose_planar, stencil_states
from gaitdeck.kinematics.profile import default_profile

PROFILE = default_profile()


def _at(hz: float, name: str):
    return analyze(get_preset(name), PROFILE, AnalysisOptions(sample_rate_hz=hz))


def _pin(r, i: int) -> np.ndarray:
    leg = int(r.stance[i])
    foot = np.array([r.feet_in_walk[leg, i, 0], r.feet_in_walk[leg, i, 1], r.feet_in_walk[leg, i, 3]])
    return np.concatenate([[leg], compose_planar(r.walk_in_world[i], foot)])


def test_away_from_contact_changes_the_stencil_is_the_window_difference():
    # in single support, where both pin the walking frame to the stance foot (in double
    # support the window differentiates the grid's blend between the feet's constraints)
    r = _at(100, "forward_walk")
    p = r.params
    changes = np.array([t for t, _, _ in contact_schedule(p).events()])
    far = [i for i in range(0, r.time_s.size, 3) if r.contact[:, i].sum() == 1
           and np.min(np.abs((r.time_s[i] - changes + p.period_s / 2) % p.period_s - p.period_s / 2)) > 0.03]
    assert len(far) > 10
    st = stencil_states(p, PROFILE, robot_model(PROFILE), r.time_s[far], r.contact[:, far],
                        np.array([_pin(r, i) for i in far]), r.summary.derivative_step_s)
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


#: presets whose feet slide against each other in double support by more than 5 mm
#: (han_figs_4_9_to_4_11: 15-16 mm): the grid's world integration pins the landing foot at the
#: first sample after its touchdown, so their double-support margins still move with the rate
SLIDING = {"han_figs_4_9_to_4_11"}


@pytest.mark.parametrize("name", sorted(set(all_presets()) - SLIDING))
def test_the_minimum_margins_and_the_verdict_do_not_depend_on_the_sample_rate(name):
    summaries = [_at(hz, name).summary for hz in (50, 100, 1000)]
    assert summaries[1].max_double_support_slip_m < 5e-3
    for field in ("min_zmp_margin_m", "min_zmp_margin_lipm_m", "min_zmp_margin_exact_m"):
        values = [getattr(s, field) for s in summaries]
        assert max(values) - min(values) <= 0.5e-3, (field, values)
    assert len({(s.stable, s.feasible, s.ok) for s in summaries}) == 1


@pytest.mark.parametrize("name", sorted(SLIDING))
def test_with_sliding_feet_the_phase_end_margins_still_do_not_depend_on_the_rate(name):
    results = [_at(hz, name) for hz in (50, 100, 1000)]
    assert results[1].summary.max_double_support_slip_m > 5e-3  # still sliding: else it joins the test above
    for r in results[1:]:
        np.testing.assert_allclose(r.phase_end_s, results[0].phase_end_s, atol=1e-12)
        np.testing.assert_allclose(r.phase_end_margins, results[0].phase_end_margins, atol=0.5e-3)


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
