"""The bridge's push gate end to end: ``gaitdeck bridge --backend physics`` in its own process
(the real physics backend, the physics gate it chooses by default), a client pushing two
gaits with no double support (the feet swap at one instant, so the analysis finds the
multi-mass ZMP outside the support polygon at the exchange, and an ankle torque peak).

The two sets are one-harmonic gaits of the fidelity benchmark's kind (stride 1.5-2 s, sway
~0.1 m, z_ground_offset 0): one walks robustly in gaitdeck's MuJoCo robot, one falls.
"""

from __future__ import annotations

import pytest

from gaitdeck.gait.analysis import analyze
from gaitdeck.gait.params import GaitParams
from gaitdeck.hardware.client import BridgeClient, BridgeError
from tests.support.gaits import FALLS, WALKS
from tests.support.processes import BridgeProcess


@pytest.fixture(scope="module")
def bridge(tmp_path_factory):
    proc = BridgeProcess(tmp_path_factory.mktemp("gate"), "physics")
    yield proc
    assert proc.terminate() == 0, "\n".join(proc.lines)


@pytest.fixture
def operator(bridge):
    with BridgeClient(bridge.url, bridge.token, name="gate-test") as c:
        c.acquire_lease(force=True)
        yield c


@pytest.mark.parametrize("doc", [WALKS, FALLS], ids=["walks", "falls"])
def test_both_sets_have_no_double_support_and_fail_the_analysis_on_the_zmp(profile, doc):
    result = analyze(GaitParams.model_validate(doc), profile)
    s = result.summary
    assert s.support_exchange == "instant" and not s.ok
    assert {w.code for w in result.warnings if w.severity == "error"} <= {"zmp_outside", "joint_torque_peak"}


def test_the_bridge_chose_the_physics_gate(bridge, operator):
    safety = operator.status()["safety"]
    assert safety["gate"] == "physics" and "walks robustly" in safety["gate_rule"]
    assert any("push gate physics" in line for line in bridge.lines)


def test_a_gait_that_walks_in_physics_is_accepted_with_a_warning_and_walks(operator):
    verdict = operator.push(WALKS, "no-ds-walks")
    assert verdict["type"] == "accepted", verdict
    assert verdict["gate"]["policy"] == "physics" and verdict["gate"]["physics"]["value"] == "walks_robustly"
    assert verdict["warnings"] and all("accepted: it walks robustly in physics" in w for w in verdict["warnings"])
    assert any("ZMP" in w for w in verdict["warnings"])
    mark = operator.mark()
    operator.start()
    operator.wait_for(lambda m: m.get("event") == "applied" and m.get("version") == "no-ds-walks", 30, since=mark)
    # the robot (the bridge's own physics backend) walks it: 5 s of the set alone, no fall
    walked = operator.mark()
    with pytest.raises(BridgeError) as no_fall:
        operator.wait_for(lambda m: m.get("event") in ("fallen", "fault"), 5.0, since=walked)
    assert no_fall.value.code == "timeout"
    assert operator.status()["state"] == "walking"
    operator.stop()
    operator.wait_for(lambda m: m.get("event") == "standing", 30, since=walked)


def test_a_gait_that_falls_in_physics_is_refused(operator):
    verdict = operator.push(FALLS, "no-ds-falls")
    assert verdict["type"] == "refused" and verdict["code"] == "invalid", verdict
    assert verdict["reasons"][0].startswith("falls in physics: falls at")
    assert verdict["gate"]["physics"]["value"] == "falls"
    assert operator.status()["staged_version"] is None


def test_an_analytic_bridge_refuses_both(tmp_path):
    proc = BridgeProcess(tmp_path, "physics", ["--gate", "analytic"])
    try:
        with BridgeClient(proc.url, proc.token, name="gate-test") as c:
            c.acquire_lease(force=True)
            assert c.status()["safety"]["gate"] == "analytic"
            for doc in (WALKS, FALLS):
                verdict = c.push(doc, "analytic")
                assert verdict["type"] == "refused" and verdict["gate"] == {"policy": "analytic", "physics": None}
                assert any("ZMP" in r for r in verdict["reasons"])
    finally:
        assert proc.terminate() == 0, "\n".join(proc.lines)
