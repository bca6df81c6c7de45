"""``gaitdeck bench --physics``'s COP section: where the measured COP parts from the ZMP.

The timed sections are reports, not tests; this one is arithmetic on deterministic rollouts:
its default row is the physics verdict's own comparison, and the servo stiffness it varies
is the compliance slope's.
"""

from __future__ import annotations

import pytest

from gaitdeck.gait.analysis import analyze
from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware.physics_rollout import PhysicsRobot
from gaitdeck.hardware.physics_verdict import simulate
from gaitdeck.server.bench.physics import COP_SLOPES, cop_sources, format_physics_benchmark


def test_cop_sources_agree_with_the_verdict_and_the_stiffness(profile):
    report = cop_sources()
    rows = report["by_slope"]
    assert [r["slope"] for r in rows] == list(COP_SLOPES) and all(r["walked"] for r in rows)
    params = get_preset("forward_walk")
    verdict = simulate(PhysicsRobot(profile), params, analyze(params, profile)).comparison
    default = rows[0]
    assert default["cop_rms_m"] == pytest.approx(verdict.cop_rms_m["multimass"], rel=1e-12)
    assert default["double_m"] == pytest.approx(verdict.cop_rms_by_support_m["double"], rel=1e-12)
    # the ankle's P gain scales as 1 / slope
    for r in rows[1:]:
        assert r["ankle_kp_nm_per_rad"] == pytest.approx(default["ankle_kp_nm_per_rad"] * 16.0 / r["slope"])
    # low-passing takes something away; 1.5x the step frequency keeps more than the step's
    for r in rows:
        assert r["below_step_m"] < r["below_1_5_step_m"] < r["cop_rms_m"]
    assert report["step_hz"] == pytest.approx(2.0 / analyze(params, profile).summary.period_s)
    text = format_physics_benchmark({"machine": {"cpu": "cpu", "cpu_count": 2, "system": "os", "python": "3"},
                                     "date": "today", "rollout": {"simulated_s": 16.0, "runs": 1, "rollout_s": 0.1,
                                                                  "realtime_factor_per_core": 160, "goals_s": 0.01,
                                                                  "tick_loop_s": 0.4, "tick_loop_realtime_factor": 40,
                                                                  "speedup": 4.0},
                                     "timestep": {"sets": 0, "steps_s": [], "outcomes": {}, "differ_from_2ms": {},
                                                  "seconds": {}}, "cop": report})
    assert f"{default['cop_rms_m'] * 1e3:.1f} (single" in text and "compliance slope 4 " in text
