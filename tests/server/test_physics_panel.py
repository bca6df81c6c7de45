"""The physics line and section of the page (server/dashboard/physics_panel.py), from
physics-state dicts as the worker reports them: every status, a stale report, the
disagreement, a set that cannot be analysed, and text from a report escaped."""

from __future__ import annotations

from gaitdeck.server.dashboard.physics_panel import physics_html, physics_line

INJECTION = "<img src=x onerror=alert(1)>"


def report(value, walked=True, agree="agree", kind="tilted left"):
    return {
        "analytic": {"ok": True, "stable": True, "feasible": True, "reasons": [], "support_exchange": "double_support"},
        "result": {"walked": walked, "fell_at_s": None if walked else 7.5, "fall_kind": None if walked else kind,
                   "fell_in": None if walked else "walk", "distance_m": 1.2, "planned_distance_m": 1.3,
                   "lateral_m": 0.1, "planned_lateral_m": 0.0, "heading_drift_rad": 0.01,
                   "peak_torque_nm": [[1.0] * 6, [2.0] * 6], "predicted_peak_torque_nm": [[1.5] * 6, [1.5] * 6],
                   "comparison": None},
        "robustness": None if value is None else {"survived": 6, "total": 11, "broken_by": [INJECTION],
                                                   "outcomes": []},
        "verdict": {"value": value, "reasons": ["walks 10.0 s after its ramps", INJECTION], "walked": walked},
        "gate": None if value is None else {"accepted": True, "policy": "physics", "reasons": [],
                                            "warnings": [INJECTION], "physics": None},
        "agree": None if value is None else agree,
    }


def test_the_line_follows_the_stages():
    assert physics_line(None, 3) == ""  # physics off: no line
    assert 'data-physics="running"' in physics_line({"version": 2, "status": "done", "report": report("marginal")}, 3)
    line = physics_line({"version": 3, "status": "stage2", "report": report(None)}, 3)
    assert 'data-physics="walked-true"' in line and 'data-version="3"' in line
    line = physics_line({"version": 3, "status": "done", "report": report("marginal", agree="disagree")}, 3)
    assert 'data-physics="marginal"' in line and "6 of 11" in line and "disagrees with the analysis" in line
    fell = physics_line({"version": 3, "status": "stage2", "report": report(None, walked=False, kind=INJECTION)}, 3)
    assert "falls at 7.50 s" in fell and "<img" not in fell
    err = physics_line({"version": 3, "status": "error", "report": None, "error": INJECTION}, 3)
    assert 'data-physics="error"' in err and "<img" not in err


def test_a_set_that_cannot_be_analysed_is_not_walked_either():
    stale = {"version": 2, "status": "done", "report": report("walks_robustly")}
    assert 'data-physics="not-run"' in physics_line(stale, 3, analysable=False)
    assert "cannot be analysed" in physics_html(stale, 3, analysable=False)


def test_the_section_says_both_verdicts_and_the_gate():
    html = physics_html({"version": 3, "status": "done", "report": report("marginal", agree="disagree"),
                         "latency_ms": {"stage1": 410.0, "stage2": 1300.0}}, 3)
    assert "analytic verdict" in html and "⚠ marginal" in html and "verdicts disagree" in html
    assert "Bridge gate (physics policy) would <b>accept</b>" in html and "stage1 410 ms" in html
    assert "<img" not in html and "&lt;img" in html
    assert "off" in physics_html(None, 3)
