"""The robot panel's HTML: the link status, the bridge's verdict, the events in words, the
recording, the pre-flight summary and the measured energy beside the predicted one.

Much of the text comes from the bridge, which may be a remote machine (its reasons, versions,
fault messages, operator names), or from the user (the URL): every such string goes through
:func:`html.escape` before viser puts it into the page (``innerHTML``).
"""

from __future__ import annotations

import html
import math

from ...hardware.push_gate import EXCUSABLE
from ...hardware.safety import describe_changes
from ...kinematics.profile import JOINTS
from .panels import BAD, GOOD, WARN, _b, _table

EVENTS_SHOWN = 8  # the latest events listed
def _e(value) -> str:
    return html.escape("" if value is None else str(value))


def _code(value) -> str:
    return f"<code>{_e(value)}</code>"


def _num(value, spec: str, default: str = "?") -> str:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return default
    return format(v, spec) if math.isfinite(v) else default


def _pct(fraction) -> str:
    try:
        return _num(float(fraction) * 100, ".0f")
    except (TypeError, ValueError):
        return "?"


#: state -> colour of the state word (unlisted states are shown plain)
STATE_COLORS = {"standing": GOOD, "walking": GOOD, "stopping": WARN, "estop": BAD, "fault": BAD, "fallen": BAD}


def status_html(st: dict) -> str:
    """The link and the bridge's status: state, versions, lease, loop timing, faults."""
    if not st.get("connected"):
        err = st.get("error")
        return ('<div class="gd-panel gd-robot-status" data-connected="false"><p><b>Robot:</b> not connected'
                + (f" ({_e(err)})" if err else "")
                + ". Connect below (empty URL: the built-in simulated robot).</p></div>")
    b = st.get("bridge") or {}
    loop = st.get("loop") or {}
    faults = b.get("faults") or []
    state = str(b.get("state") or "?")
    color = STATE_COLORS.get(state)
    style = f' style="color:{color}"' if color else ""
    word = f'<b class="gd-robot-state"{style}>{_e(state)}</b>'
    ramp = b.get("ramp") if isinstance(b.get("ramp"), dict) else None
    rtt = st.get("rtt_ms")
    items = [
        f"state {word}" + (f" — {_e(b['reason'])}" if b.get("reason") else ""),
    ]
    if state == "walking":  # the phase within the cycle, live (RobotLink.status takes it from the telemetry)
        cycles = b.get("cycles")
        items.append(f'gait phase <span class="gd-robot-phase">{_num(b.get("phase"), ".2f")}</span>'
                     + (f" (cycle {_num(math.floor(cycles) + 1, '.0f')})"
                        if isinstance(cycles, (int, float)) and not isinstance(cycles, bool) and math.isfinite(cycles)
                        else ""))
    items += [
        f"applied {_code(b.get('applied_version') or '—')}, staged {_code(b.get('staged_version') or '—')}"
        + (f", ramp {_e(ramp.get('kind'))} {_pct(ramp.get('progress'))} %" if ramp else ""),
        f"operator lease: {_e(b.get('operator') or 'free')}; {_e(b.get('clients', 0))} client(s)",
    ]
    if loop.get("ticks"):
        items.append(f"loop {_num(b.get('rate_hz'), 'g')} Hz: late p99 {_num(loop.get('late_p99_ms'), '.2f')} ms, "
                     f"missed {_e(loop.get('missed_ticks', 0))}")
    for f in faults[:5]:
        f = f if isinstance(f, dict) else {"message": f}
        code = f" {_e(f['code'])}" if f.get("code") else ""
        items.append(f'<b style="color:{BAD}">fault</b>{code}: {_e(f.get("message"))}')
    head = (f"<p><b>Robot:</b> {'built-in ' if st.get('builtin') else ''}{_e(st.get('backend') or '?')} at "
            f"{_code(st.get('url'))}" + (f", link {_num(rtt, '.1f')} ms" if rtt is not None else "") + "</p>")
    return (f'<div class="gd-panel gd-robot-status" data-connected="true" data-state="{_e(state)}">' + head
            + "<ul>" + "".join(f"<li>{i}</li>" for i in items) + "</ul></div>")


def _reasons(reasons, limit: int = 8) -> str:
    reasons = list(reasons or [])
    if not reasons:
        return ""
    more = f"<li>… and {len(reasons) - limit} more</li>" if len(reasons) > limit else ""
    return "<ul>" + "".join(f"<li>{_e(r)}</li>" for r in reasons[:limit]) + more + "</ul>"


def verdict_html(verdict: dict | None) -> str:
    """The bridge's answer to a push: accepted (when it applies) or refused (its reasons)."""
    if not verdict:
        return ""
    version = _code(verdict.get("version") or "?")
    if verdict.get("type") == "unknown":  # the link went before the answer (RobotLink.push)
        return (f'<div class="gd-panel gd-robot-verdict" data-verdict="unknown"><p><b style="color:{WARN}">? no verdict '
                f"on {version}</b>: no answer came (the link went or the answer timed out); it may be staged on "
                "the bridge (its status says).</p>" + _reasons(verdict.get("reasons")) + "</div>")
    if verdict.get("type") == "accepted":
        applies = verdict.get("applies")
        warnings = verdict.get("warnings") or []
        return (f'<div class="gd-panel gd-robot-verdict" data-verdict="accepted"><p>'
                f'<b style="color:{GOOD}">✓ {version} accepted</b>' + (f": applies {_e(applies)}" if applies else "")
                + ".</p>" + (f'<p style="color:{WARN}">with warnings:</p>' + _reasons(warnings) if warnings else "")
                + "</div>")
    return (f'<div class="gd-panel gd-robot-verdict" data-verdict="refused"><p><b style="color:{BAD}">✗ {version} '
            "refused</b> by the bridge; the robot goes on with what it walks.</p>"
            + _reasons(verdict.get("reasons")) + "</div>")


def message_html(text: str, reasons=()) -> str:
    """A refused or failed action (the link's error and the bridge's reasons)."""
    return (f'<div class="gd-panel gd-robot-message"><p><b style="color:{BAD}">Refused / failed:</b> {_e(text)}</p>'
            + _reasons(reasons) + "</div>")


#: how an old bridge's "standing" event (no ``cause``) names its cause in its reason
_STANDING_CAUSE = {"heartbeat lost": "watchdog", "stopped": "stop", "reset": "reset", "opened": "opened"}


def _join(reasons) -> str:
    return "; ".join(str(r) for r in reasons) if isinstance(reasons, list) and reasons else "no reason given"


def event_words(ev: dict) -> tuple[str, str, str] | None:
    """(kind, cause, sentence) for an event an operator must see (a refusal, an abandoned or
    interrupted set, a stand-down with its cause, an e-stop, fault or fall, the lease taken),
    None for the rest (staged, applying, applied, ...). Plain text: escaped by the caller."""
    kind, reason, version = ev.get("event"), ev.get("reason") or "", ev.get("version") or "?"
    if kind == "refused":
        what = f"{ev['command']}" if ev.get("command") else f"push of {version}"
        return kind, "", f"{what} refused: {_join(ev.get('reasons'))}"
    if kind == "abandoned":
        return kind, "", f"{version} abandoned: {reason}"
    if kind == "interrupted":
        return kind, "", f"{version} interrupted during its {ev.get('ramp') or '?'} ramp: {reason}"
    if kind == "watchdog":
        return kind, "watchdog", f"watchdog (heartbeat lost): {reason}"
    if kind == "stopping":
        return kind, "stop", f"stop: {reason.removeprefix('stop: ') or 'finishing the cycle, then standing'}"
    if kind == "standing":
        cause = ev.get("cause") or _STANDING_CAUSE.get(reason, "")
        words = {"watchdog": "stood down: heartbeat lost (watchdog)", "stop": "stood down after a stop",
                 "reset": "reset: standing again"}.get(cause)
        return (kind, cause, words) if words else None
    if kind in ("estop", "fault", "fallen"):
        label = {"estop": "e-stop", "fault": "fault", "fallen": "fell"}[kind]
        return kind, kind, f"{label}: {reason}"
    if kind == "lease_lost":
        return kind, "", f"the operator lease was taken by {ev.get('by') or '?'}: commands need it again"
    return None


_EVENT_COLORS = {"refused": BAD, "abandoned": BAD, "watchdog": BAD, "estop": BAD, "fault": BAD, "fallen": BAD,
                 "lease_lost": WARN, "interrupted": WARN, "stopping": WARN, "standing": GOOD}


def events_html(events) -> str:
    """What the robot did that an operator must see, newest first, in words (event_words)."""
    items = []
    for ev in reversed(list(events or [])):
        said = event_words(ev) if isinstance(ev, dict) else None
        if said is None:
            continue
        kind, cause, words = said
        color = _EVENT_COLORS.get(kind)
        items.append(f'<li data-event="{_e(kind)}" data-cause="{_e(cause)}"'
                     + (f' style="color:{color}"' if color else "") + f">{_e(words)}</li>")
        if len(items) == EVENTS_SHOWN:
            break
    if not items:
        return ""
    return ('<div class="gd-panel gd-robot-events"><p><b>What the robot did</b> (newest first)</p><ul>'
            + "".join(items) + "</ul></div>")


def recording_html(recording: dict | None, last_recording: str | None) -> str:
    if not recording and not last_recording:
        return ""
    out = ['<div class="gd-panel gd-robot-recording">']
    if recording:
        out.append(f"<p>recording: {_e(recording.get('messages'))} messages</p>")
    if last_recording:
        out.append('<p><a href="/api/robot/recording" download>download the last recording</a> (MCAP)</p>')
    out.append("</div>")
    return "".join(out)


def bridge_min_margin_m(bridge: dict | None) -> float | None:
    """The bridge's minimum ZMP margin [m] from its status (``safety.min_zmp_margin_m``), or
    None: not connected, an older bridge that does not send it, or not a finite number."""
    safety = bridge.get("safety") if isinstance(bridge, dict) else None
    value = safety.get("min_zmp_margin_m") if isinstance(safety, dict) else None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return float(value)


def preflight_html(state, base=None, bridge: dict | None = None, verdict: dict | None = None,
                   physics: dict | None = None) -> str:
    """Pre-flight of the session's set (``state``: a SessionState): its ZMP margin against the
    bridge's minimum, worst joint speed and torque, the fields that differ from ``base`` (the
    last accepted push), what the robot walks (``bridge``: its status, None when not
    connected) and the bridge's last verdict. A margin below the bridge's minimum is a sure
    refusal even when the session's own threshold passes it, under the bridge's analytic gate;
    under its physics gate (``safety.gate``) an analytic error physics can excuse is left to
    the physics verdict (``physics``: this set's physics report, when the page has it)."""
    r = state.result
    if state.error is not None or r is None:
        return ('<div class="gd-panel gd-preflight" data-ok="false"><p><b>Pre-flight:</b> '
                f'<span style="color:{BAD}">the current set cannot be analysed; it would be refused.</span></p></div>')
    s = r.summary
    ws, wt = s.worst_joint_speed, s.worst_joint_torque
    minimum = bridge_min_margin_m(bridge)
    below = minimum is not None and s.min_zmp_margin_m < minimum
    good = s.ok and not below
    safety = bridge.get("safety") if isinstance(bridge, dict) else None
    physics_gate = isinstance(safety, dict) and safety.get("gate") == "physics"
    hard = [w for w in r.warnings if w.severity == "error" and w.code not in EXCUSABLE]
    gate = (physics or {}).get("gate") if isinstance(physics, dict) else None
    if good:
        ok = f'<span style="color:{GOOD}">✓ OK</span>'
    elif physics_gate and not hard:
        if gate is None:
            ok = (f'<span style="color:{WARN}">⚠ analytic ZMP error only: the bridge\'s physics gate decides '
                  "(its physics verdict is still running)</span>")
        elif gate.get("accepted"):
            good = True
            ok = (f'<span style="color:{WARN}">⚠ accepted by the physics gate: it walks robustly in physics, '
                  "whatever the analytic ZMP says</span>")
        else:
            ok = f'<span style="color:{BAD}">✗ NOT OK: the bridge\'s physics gate will refuse it</span>'
    else:
        ok = f'<span style="color:{BAD}">✗ NOT OK: the bridge will refuse it</span>'
    needs = ("needs at least the bridge's minimum" if minimum is None
             else f"the bridge needs ≥ {_num(minimum * 1000, '.3g')} mm")
    items = [f'ZMP margin <span class="gd-zmp-margin">{_num(s.min_zmp_margin_m * 1000, ".1f")} mm</span> '
             f"({needs})" + (f' <b style="color:{BAD}">below the bridge\'s minimum</b>' if below else ""),
             f"worst speed {_e(ws['leg'])} {_e(ws['joint'])} {_num(ws['ratio'] * 100, '.0f')} % of the servos'",
             f"worst torque {_e(wt['leg'])} {_e(wt['joint'])} {_num(wt['ratio'] * 100, '.0f')} % of the torque line"]
    if base is not None:
        changes = describe_changes(base, state.params)
        items.append(f"{len(changes)} field(s) differ from the last pushed set"
                     + (": " + ", ".join(_code(c["field"]) for c in changes[:6]) + (" …" if len(changes) > 6 else "")
                        if changes else ""))
    if bridge is not None:
        items.append(f"robot walks {_code(bridge.get('applied_version') or '—')}")
    if verdict:
        v = _code(verdict.get("version") or "?")
        if verdict.get("type") == "accepted":
            items.append(f'last push {v}: <b style="color:{GOOD}">accepted</b>')
        elif verdict.get("type") == "unknown":
            items.append(f'last push {v}: <b style="color:{WARN}">no verdict</b> (no answer came; it may be staged '
                         "on the bridge)")
        else:
            n = len(verdict.get("reasons") or [])
            items.append(f'last push {v}: <b style="color:{BAD}">refused</b> ({n} reason{"" if n == 1 else "s"})'
                         + _reasons(verdict.get("reasons"), 3))
    return (f'<div class="gd-panel gd-preflight" data-ok="{"true" if good else "false"}">'
            f"<p><b>Pre-flight of this set</b> ({ok})</p>"
            + "<ul>" + "".join(f"<li>{i}</li>" for i in items) + "</ul></div>")


def energy_comparison_html(result, measured: dict | None) -> str:
    """Predicted (analysis) and measured (telemetry) energy, one leg, Table 7.1 layout."""
    if result is None:
        return ""
    pred = {row.joint: row for row in result.energy.rows}
    meas = {row.get("joint"): row for row in (measured or {}).get("rows", []) if isinstance(row, dict)}
    rows = []
    for j in JOINTS:
        p, m = pred.get(j), meas.get(j) or {}
        rows.append([j.replace("_", " "), f"{p.current_a:.3f}", _num(m.get("current_a"), ".3f", "—"),
                     f"{p.energy_j:.1f}", _num(m.get("energy_j"), ".1f", "—")])
    e = result.energy
    mt = measured or {}
    rows.append([_b("total"), _b(f"{e.total_current_a:.3f}"), _b(_num(mt.get("total_current_a"), ".3f", "—")),
                 _b(f"{e.total_energy_j:.1f}"), _b(_num(mt.get("total_energy_j"), ".1f", "—"))])
    return ('<div class="gd-panel gd-robot-energy"><p><b>Energy, one leg</b> (Table 7.1 layout; measured = mean of '
            "both legs over the last 9 s)</p>"
            + _table(["joint", "predicted A", "measured A", "predicted J", "measured J"], rows, numeric_from=1)
            + "</div>")
