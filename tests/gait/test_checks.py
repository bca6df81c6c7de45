"""The checks (gait/checks.py): each reads the cycle and gives warnings and summary fields back."""

import dataclasses

import numpy as np

import pytest

from gaitdeck.gait import analysis, checks
from gaitdeck.gait.analysis import AnalysisOptions, analyze
from gaitdeck.gait.checks import CHECKS, Summary, Verdict, judge
from gaitdeck.gait.params import GaitParams
from gaitdeck.gait.presets import get_preset

JUDGE_FIELDS = {"stable", "feasible", "ok", "reasons", "period_s", "samples", "derivative_step_s"}


def with_changes(name: str, **changes) -> GaitParams:
    doc = get_preset(name).model_dump(mode="json")
    doc.update(changes)
    return GaitParams.model_validate(doc)


def codes(result) -> list[str]:
    return [w.code for w in result.warnings]


@pytest.fixture(scope="module")
def cycle():
    """The Cycle analyze hands to judge for forward_walk (caught on its way)."""
    seen = []

    def spy(c, checks=CHECKS):
        seen.append(c)
        return judge(c, checks)

    mp = pytest.MonkeyPatch()
    mp.setattr(analysis, "judge", spy)
    try:
        analyze(get_preset("forward_walk"))
    finally:
        mp.undo()
    return seen[0]


def test_every_summary_field_comes_from_exactly_one_check(cycle):
    given = [set(check(cycle).fields) for check in CHECKS]
    assert sum(len(f) for f in given) == len(set().union(*given))  # no field from two checks
    assert set().union(*given) == {f.name for f in dataclasses.fields(Summary)} - JUDGE_FIELDS


def test_judge_gives_the_same_summary_as_analyze(cycle):
    warnings, summary = judge(cycle)
    expected = analyze(get_preset("forward_walk"))
    assert summary == expected.summary and warnings == expected.warnings


def test_a_check_added_to_the_list_runs_and_its_errors_are_reasons(cycle):
    def always_falls(c):
        w = checks.GaitWarning("test_fall", "error", "falls for the test", 0.0)
        return Verdict((w,), stable=False)

    def no_fields(c):
        return Verdict(fields={})

    warnings, summary = judge(cycle, CHECKS + (always_falls, no_fields))
    assert warnings[-1].code == "test_fall"
    assert summary.reasons[-1] == "falls for the test"
    assert not summary.stable and not summary.ok
    assert summary.feasible == judge(cycle)[1].feasible


def test_reasons_are_the_error_messages_in_order_and_ok_is_stable_and_feasible():
    r = analyze(with_changes("forward_walk", hip_height=0.5))
    assert r.summary.reasons == tuple(w.message for w in r.warnings if w.severity == "error")
    assert r.summary.reasons  # this set fails somewhere
    assert r.summary.ok == (r.summary.stable and r.summary.feasible)


def test_the_thresholds_that_were_literals_are_options_with_the_same_defaults():
    o = AnalysisOptions()
    assert (o.recommended_torque_fraction, o.min_foot_distance_m, o.max_touchdown_speed_m_s) == (0.2, 0.01, 0.1)
    for name, bad in (("recommended_torque_fraction", 0.0), ("min_foot_distance_m", -0.01),
                      ("max_touchdown_speed_m_s", float("nan"))):
        with pytest.raises(ValueError, match=name):
            AnalysisOptions(**{name: bad})


def test_the_recommended_torque_fraction_decides_the_warning_and_is_its_limit():
    p = get_preset("march_in_place")
    default = analyze(p)
    w = next(w for w in default.warnings if w.code == "torque_above_recommended")
    relaxed = analyze(p, options=AnalysisOptions(recommended_torque_fraction=1.0))
    assert "torque_above_recommended" not in codes(relaxed)
    strict = analyze(p, options=AnalysisOptions(recommended_torque_fraction=0.1))
    w_strict = next(w for w in strict.warnings if w.code == "torque_above_recommended")
    assert w_strict.limit == pytest.approx(w.limit / 2, rel=1e-12)


def test_the_foot_distance_option_decides_when_the_soles_pass_too_close():
    p = with_changes("march_in_place", stance_width=0.16)  # soles 20 mm apart at their closest
    assert "feet_close" not in codes(analyze(p))
    r = analyze(p, options=AnalysisOptions(min_foot_distance_m=0.03))
    w = next(w for w in r.warnings if w.code == "feet_close")
    assert w.limit == 0.03 and w.value == pytest.approx(r.summary.min_foot_distance_m)
    assert w.value < 0.03 and r.summary.ok == analyze(p).summary.ok  # a warning, not an error


def test_the_touchdown_speed_option_decides_when_a_landing_is_hard():
    p = with_changes("forward_walk", z_ground_offset=-0.01)
    hard = analyze(p)
    w = next(w for w in hard.warnings if w.code == "hard_touchdown")
    assert w.limit == 0.1 and w.value == hard.summary.max_touchdown_speed_m_s > 0.1
    soft = analyze(p, options=AnalysisOptions(max_touchdown_speed_m_s=w.value + 0.01))
    assert "hard_touchdown" not in codes(soft)
    assert soft.summary.max_touchdown_speed_m_s == hard.summary.max_touchdown_speed_m_s


def test_the_longest_torque_excess_wraps_around_the_cycle():
    from types import SimpleNamespace

    from gaitdeck.gait.checks import longest_excess_s

    n, period = 20, 2.0
    torque = np.zeros((2, n, 6))
    available = np.ones((2, n, 6))
    torque[1, [18, 19, 0, 1, 2], 4] = 2.0  # 5 samples across the wrap
    torque[0, 5:8, 1] = -3.0  # 3 samples, negative
    c = SimpleNamespace(joint_torques=torque, available_torque=available, params=SimpleNamespace(period_s=period))
    assert longest_excess_s(c) == pytest.approx(5 * period / n)
    torque[0, :, 2] = 5.0  # all the time
    assert longest_excess_s(c) == pytest.approx(period)


def test_a_torque_peak_is_told_from_a_sustained_excess(profile):
    from gaitdeck.gait.analysis import AnalysisOptions
    from gaitdeck.gait.params import GaitParams
    from tests.support.gaits import WALKS

    params = GaitParams.model_validate(WALKS)
    result = analyze(params, profile)
    peak = [w for w in result.warnings if w.code == "joint_torque_peak"]
    assert peak and "a peak of" in peak[0].message and not result.summary.feasible
    over = result.summary.worst_joint_torque["longest_excess_s"]
    assert 0 < over <= 0.1
    strict = analyze(params, profile, AnalysisOptions(sustained_torque_s=over / 2))
    assert [w.code for w in strict.warnings if w.code.startswith("joint_torque")] == ["joint_torque"]
