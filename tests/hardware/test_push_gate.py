"""The bridge's gate (hardware/push_gate.py): every combination of the analytic findings and
the physics verdict, under both policies."""

from __future__ import annotations

import pytest

from gaitdeck.gait.analysis import analyze
from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware.physics_verdict import Verdict
from gaitdeck.hardware.push_gate import EXCUSABLE, Finding, decide, describe_policy, findings_of

ZMP = Finding("zmp_outside", "multi-mass ZMP (Eq. 4.3) outside the support polygon")
FLIGHT = Finding("no_support", "no foot on the ground from t = 0.5 s")
SPEED = Finding("joint_speed", "right knee needs 9 rad/s")
ROBUST = Verdict("walks_robustly", ("walks 10.0 s after its ramps", "and under every model variation", "survives 9 of 11"),
                 True)
MARGINAL = Verdict("marginal", ("walks 10.0 s after its ramps", "but falls with mass +10 %", "survives 6 of 11"), True)
FALLS = Verdict("falls", ("falls at 7.00 s (tilted left, during the walk)", "and under every model variation",
                          "survives 0 of 11"), False)
#: the nominal robot fell, a model variation walked: marginal, and still refused
FELL_MARGINAL = Verdict("marginal", ("falls at 8.10 s (tilted forward, during the walk)", "but walks with mass -10 %",
                                     "survives 1 of 11"), False)
WALKED = Verdict(None, ("walks 10.0 s after its ramps", "robustness not yet run"), True)
FELL = Verdict(None, ("falls at 6.00 s (sank, during the entry)", "robustness not yet run"), False)


@pytest.mark.parametrize("findings, physics, accepted, warned", [
    ([], ROBUST, True, False),
    ([ZMP, FLIGHT], ROBUST, True, True),  # a support exchange the plan cannot follow, but it walks
    ([], MARGINAL, True, True),
    ([ZMP], MARGINAL, False, False),  # neither judge vouches for it
    ([], FALLS, False, False),
    ([SPEED], ROBUST, False, False),  # physics cannot excuse the servo's speed
    ([SPEED, ZMP], MARGINAL, False, False),
    ([], FELL_MARGINAL, False, False),  # the nominal robot fell: refused whatever the variations did
    ([], WALKED, True, True),  # nothing to excuse: the nominal walk decides, robustness left to the dashboard
    ([], FELL, False, False),
    ([SPEED], WALKED, False, False),
])
def test_the_physics_policy(findings, physics, accepted, warned):
    d = decide(findings, "physics", physics)
    assert d.accepted is accepted and d.policy == "physics" and bool(d.warnings) is warned
    if not accepted:
        assert d.reasons
    if SPEED in findings:
        assert SPEED.message in d.reasons
    if physics is FALLS:
        assert d.reasons[0].startswith("falls in physics: falls at 7.00 s")
    if physics in (FELL_MARGINAL, FELL):
        assert d.reasons[0].startswith("falls in physics: falls at")
    if physics is WALKED and accepted:
        assert "robustness was not judged at the push" in d.warnings[0]
    if accepted and ZMP in findings:
        assert any("walks robustly in physics" in w for w in d.warnings)


def test_the_analytic_policy_refuses_any_error():
    assert decide([], "analytic").accepted
    d = decide([ZMP], "analytic")
    assert not d.accepted and d.reasons == (ZMP.message,)
    assert "any analytic error" in describe_policy("analytic") and "walks robustly" in describe_policy("physics")


def test_the_physics_policy_needs_a_three_valued_verdict():
    with pytest.raises(ValueError, match="physics"):
        decide([], "physics", None)
    with pytest.raises(ValueError, match="physics"):
        decide([], "physics", Verdict(None, ("walks",)))  # not even the nominal walk's outcome
    with pytest.raises(ValueError, match="three-valued"):
        decide([ZMP], "physics", WALKED)  # an excusable finding needs the disturbance set
    with pytest.raises(ValueError, match="policy"):
        decide([], "lenient", ROBUST)


def test_findings_are_the_analysis_errors_with_their_codes(profile):
    result = analyze(get_preset("han_figs_4_9_to_4_11"), profile)
    found = findings_of(result, "its entry sway")
    assert found and all(f.text.startswith("its entry sway: ") for f in found)
    assert {f.code for f in found} == {w.code for w in result.warnings if w.severity == "error"}
    assert "double_support_conflict" not in EXCUSABLE
