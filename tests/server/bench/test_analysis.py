"""Smoke test of ``gaitdeck bench``: it runs, reports every field, and the baseline agrees.

Nothing here asserts on speed: timings on a shared CI machine say nothing, and the
benchmark is a report (see the README), not a test.
"""

from __future__ import annotations

import json
import math

from gaitdeck.server.bench.analysis import AGREEMENT_TOLERANCE_RAD, SCALES
from gaitdeck.server.bench.cli import main


def _positive(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


def test_quick_json_report(capsys):
    assert main(["--quick", "--json"]) == 0
    out = capsys.readouterr().out
    report = json.loads(out)  # --json prints JSON only

    for key in ("preset", "period_s", "analysis", "baseline", "speedup_vs_baseline", "flatness", "agreement",
                "targets", "machine"):
        assert key in report, key
    assert report["preset"] == "forward_walk"
    assert report["quick"] is True

    cases = [row["case"] for row in report["analysis"]]
    assert cases == [f"{s}x" for s in SCALES]
    samples = [row["samples"] for row in report["analysis"]]
    assert samples[0] >= 100  # one 1.5 s cycle at 100 samples/s
    assert samples[1] == 10 * samples[0] and samples[2] == 100 * samples[0]
    for row in report["analysis"]:
        for key in ("median_ms", "min_ms", "max_ms", "us_per_sample", "per_sample_vs_1x"):
            assert _positive(row[key]), (row["case"], key, row[key])
        assert row["repeats"] >= 1

    assert report["baseline"], "the baseline must be timed at least at 1x"
    assert report["baseline"][0]["case"] == "1x"
    for row in report["baseline"]:
        for key in ("median_ms", "us_per_sample", "ik_iterations_per_solve"):
            assert _positive(row[key]), (row["case"], key, row[key])
        assert row["ik_unconverged"] == 0
        assert row["max_joint_angle_diff_rad"] < AGREEMENT_TOLERANCE_RAD
        assert row["max_com_diff_m"] < 1e-6
    assert _positive(report["speedup_vs_baseline"]["1x"])

    ag = report["agreement"]
    assert ag["ok"] is True
    assert 0 <= ag["max_joint_angle_diff_rad"] < AGREEMENT_TOLERANCE_RAD

    fl = report["flatness"]
    assert _positive(fl["max_over_min"]) and fl["max_over_min"] >= 1.0
    assert set(fl["vs_1x"]) == set(cases)

    im = report["imported"]  # CHARLI-2 through its own URDF, timed beside the shipped profile
    assert im["kinematics"] == "closed_form" and _positive(im["ratio"]) and _positive(im["import_ms"])
    assert im["numerical"]["kinematics"] == "numerical" and _positive(im["numerical"]["ratio"])

    names = [t["name"] for t in report["targets"]]
    assert len(names) == 3
    for t in report["targets"]:
        assert isinstance(t["met"], bool) and _positive(t["value"])

    m = report["machine"]
    for key in ("cpu_count", "cpu", "python", "numpy", "pinocchio", "date"):
        assert key in m, key


def test_text_report_names_targets(capsys):
    assert main(["--quick"]) == 0
    out = capsys.readouterr().out
    assert "gaitdeck" in out and "baseline" in out
    assert "1x median <= 2 ms:" in out
    assert ("MISSED" in out) or ("met" in out)
    assert "pinocchio" in out and "CPUs" in out
