"""The physics verdict in the page: a line under the analytic verdict and a section of the
status panel (HTML builders, plain functions of the physics state's dict, testable without a
server). Where the analytic and the physics verdicts disagree it says so, and says which the
bridge's gate follows (``hardware/push_gate.py``)."""

from __future__ import annotations

import html
import math

from .panels import BAD, GOOD, WARN, _mm

LABELS = {"walks_robustly": ("✓ walks robustly", GOOD), "marginal": ("⚠ marginal", WARN),
          "falls": ("✗ falls", BAD)}
RUNNING = {"waiting": "waiting for the change to settle", "stage1": "walking it in physics…",
           "stage2": "disturbance set running…"}


def _current(state: dict | None, version: int | None) -> dict | None:
    """The report if it is of ``version`` (the set shown), else None."""
    if state is None or state.get("report") is None or (version is not None and state.get("version") != version):
        return None
    return state["report"]


def _walked(report: dict) -> str:
    r = report["result"]
    if r["walked"]:
        return f'<span style="color:{GOOD};font-weight:600">✓ walks</span>'
    return (f'<span style="color:{BAD};font-weight:600">✗ falls at {r["fell_at_s"]:.2f} s</span> '
            f'({html.escape(r["fall_kind"] or "")}, in the {html.escape(r["fell_in"] or "walk")})')


NOT_ANALYSED = "not run: the set cannot be analysed (see the error above)"


def physics_line(state: dict | None, version: int | None, analysable: bool = True) -> str:
    """One line for the top of the controls: the physics verdict of the set shown, or what runs
    (``analysable`` False: the live set has an analysis error, so it is not walked either)."""
    if state is None:
        return ""
    if not analysable:
        return (f'<span class="gd-physics" data-version="{int(version or 0)}" data-physics="not-run">'
                f"physics: {NOT_ANALYSED}</span>")
    report = _current(state, version)
    status = state.get("status")
    tag = f'class="gd-physics" data-version="{int(state.get("version") or 0)}"'
    if status == "error" and state.get("version") == version:
        why = html.escape(state.get("error") or "failed")
        return f'<span {tag} data-physics="error" style="color:{BAD}">physics: {why}</span>'
    if report is None:  # no version in it: over a drag the line stays as it is, and is not sent again
        return f'<span class="gd-physics" data-physics="running">physics: {RUNNING.get(status, "…")}</span>'
    value = report["verdict"]["value"]
    if value is None:
        return (f'<span {tag} data-physics="walked-{str(report["result"]["walked"]).lower()}">'
                f'physics: {_walked(report)} · {RUNNING["stage2"]}</span>')
    text, color = LABELS[value]
    robust = report["robustness"]
    agree = report.get("agree")
    tail = " · " + _b_color("disagrees with the analysis", WARN) if agree == "disagree" else ""
    return (f'<span {tag} data-physics="{value}">physics: '
            f'<span style="color:{color};font-weight:600">{text}</span> '
            f'({robust["survived"]} of {robust["total"]} disturbances){tail}</span>')


def _b_color(text: str, color: str) -> str:
    return f'<span style="color:{color};font-weight:600">{html.escape(text)}</span>'


def physics_html(state: dict | None, version: int | None, analysable: bool = True) -> str:
    """The status panel's physics section: both verdicts, the gate, the walk against the plan."""
    if state is None:
        return ('<div class="gd-panel gd-physics-panel"><p><b>Physics</b>: off (gaitdeck serve --no-physics)</p>'
                "</div>")
    if not analysable:
        return f'<div class="gd-panel gd-physics-panel"><p><b>Physics</b>: {NOT_ANALYSED}</p></div>'
    report = _current(state, version)
    out = ['<div class="gd-panel gd-physics-panel"><p><b>Physics</b> (the bridge\'s MuJoCo robot, from stand '
           "through the entry)</p>"]
    if report is None:
        out.append(f"<p><i>{html.escape(RUNNING.get(state.get('status'), state.get('error') or '…'))}</i></p></div>")
        return "".join(out)
    r = report["result"]
    analytic = report["analytic"]
    value = report["verdict"]["value"]
    verdict_text = LABELS[value][0] if value else "walked" if r["walked"] else "fell"
    rows = [("analytic verdict", "stable and feasible" if analytic["ok"] else
             ", ".join(x for x in ("unstable" if not analytic["stable"] else "",
                                   "not feasible" if not analytic["feasible"] else "") if x)),
            ("physics verdict", verdict_text + ("" if value else " · disturbance set running…")),
            ("outcome", _walked(report))]
    if r["walked"]:
        rows.append(("walk vs plan", f'{r["distance_m"]:.2f} m forward (plan {r["planned_distance_m"]:.2f}), '
                                     f'{r["lateral_m"]:.2f} m left (plan {r["planned_lateral_m"]:.2f}), drift '
                                     f'{math.degrees(r["heading_drift_rad"]):.1f}°'))
    c = r.get("comparison")
    if c:
        split = c.get("cop_rms_by_support_m") or {}
        rows.append(("COP vs ZMP (RMS)", ", ".join(f"{k} {_mm(v)}" for k, v in c["cop_rms_m"].items())
                     + f"; COM {_mm(c['com_rms_m'])}; multi-mass in single support {_mm(split.get('single'))}, "
                       f"in double {_mm(split.get('double'))}"))
    if r.get("predicted_peak_torque_nm"):
        measured = max(max(leg) for leg in r["peak_torque_nm"])
        predicted = max(max(leg) for leg in r["predicted_peak_torque_nm"])
        rows.append(("peak torque", f"{measured:.1f} N·m measured, {predicted:.1f} predicted"))
    robust = report.get("robustness")
    if robust:
        broken = ", ".join(robust["broken_by"]) or "nothing"
        rows.append(("disturbances", f'survives {robust["survived"]} of {robust["total"]}; broken by '
                                     f"{html.escape(broken)}"))
    out.append('<table class="gd-table"><tbody>' + "".join(f"<tr><td>{k}</td><td>{v}</td></tr>" for k, v in rows)
               + "</tbody></table>")
    if value:
        out.append("<ul>" + "".join(f"<li>{html.escape(x)}</li>" for x in report["verdict"]["reasons"]) + "</ul>")
    gate = report.get("gate")
    if gate:
        if report.get("agree") == "disagree":
            out.append(f'<p style="color:{WARN}"><b>The analytic and physics verdicts disagree.</b> The bridge\'s '
                       "gate follows physics where the analysis's only objection is the ZMP (its physics "
                       "policy); errors physics cannot excuse refuse whatever physics says.</p>")
        word = "accept" if gate["accepted"] else "refuse"
        out.append(f"<p>Bridge gate (physics policy) would <b>{word}</b> this set"
                   + "".join(f"<br>· {html.escape(x)}" for x in gate["reasons"] + gate["warnings"]) + "</p>")
    lat = state.get("latency_ms") or {}
    if lat:
        out.append('<p class="gd-small">physics ' + " · ".join(f"{k} {v:.0f} ms" for k, v in sorted(lat.items()))
                   + f" after the analysis · version {state.get('version')}</p>")
    out.append("</div>")
    return "".join(out)
