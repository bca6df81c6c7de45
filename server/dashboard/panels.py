"""The read-only panels: status verdict, plots (uPlot), top view (SVG), energy table.

Each panel holds its viser handles and has ``update(...)``; the text builders are plain
functions of the result so they can be tested without a server.

The text panels are HTML (``gui.add_html``), not markdown: every browser re-renders a
changed markdown element by parsing it into a React tree, which for the status table was
most of the page's script time on a slider change (10-25 ms of the frame that applies the
redraw, in software-rendered headless Chromium); HTML is one ``innerHTML``.
"""

from __future__ import annotations

import html
import math

import numpy as np
import viser
import viser.uplot as uplot

from ...gait.analysis import GaitResult
from ...gait.checks import Summary
from ...kinematics.profile import JOINTS, LEGS
from ._props import assign
from .geometry import LEG_COLORS, decimate

JOINT_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")


def _rgb(c) -> str:
    return "#%02x%02x%02x" % tuple(int(v) for v in c)


def _mm(m: float) -> str:
    return "n/a" if m is None or not math.isfinite(m) else f"{m * 1000:.1f} mm"


def _joint(d: dict) -> str:
    return f"{d['leg']} {d['joint'].replace('_', ' ')}"


def _where_error(err: dict) -> str:
    bits = []
    if err.get("field"):
        bits.append(f"field `{err['field']}`")
    if err.get("leg"):
        bits.append(f"{err['leg']} leg")
    if err.get("time_s") is not None:
        bits.append(f"t = {err['time_s']:.3f} s")
    return ", ".join(bits)


GOOD, BAD, WARN = "#1a9c4a", "#d0342c", "#c77c00"


def _tag(ok: bool, yes: str, no: str) -> str:
    """A coloured verdict word (✓ / ✗ are in every common font; emoji are not)."""
    return f'<span style="color:{GOOD if ok else BAD};font-weight:600">{"✓ " + yes if ok else "✗ " + no}</span>'


def verdict_line(summary: Summary | None, error: dict | None) -> str:
    """One line for the top of the control panel: the verdict, or the error."""
    if error is not None:
        where = _where_error(error)
        return (f'<span class="gd-verdict" data-verdict="error" style="color:{BAD};font-weight:600">✗ cannot analyse'
                f'{" (" + html.escape(where) + ")" if where else ""}</span>: showing the last good gait')
    if summary is None:
        return "… analysing"
    s = summary
    return (f'<span class="gd-verdict" data-verdict="{"ok" if s.ok else "not-ok"}">'
            f'{_tag(s.stable, "stable", "unstable")} · {_tag(s.feasible, "feasible", "not feasible")}</span>'
            f" · ZMP margin {_mm(s.min_zmp_margin_m)} at t = {s.min_zmp_margin_time_s:.2f} s")


def _b(text: str) -> str:
    return f"<b>{text}</b>"


def summary_rows(s: Summary) -> list[tuple[str, str]]:
    """(quantity, value) rows of the status table (units in every value; HTML fragments)."""
    ws, wt = s.worst_joint_speed, s.worst_joint_torque
    return [
        ("stable (multi-mass ZMP, Eq. 4.3)", "yes" if s.stable else _b("no")),
        ("min ZMP margin", f"{_mm(s.min_zmp_margin_m)} at t = {s.min_zmp_margin_time_s:.3f} s"),
        ("min LIPM ZMP margin (Eq. 4.5)", f"{_mm(s.min_zmp_margin_lipm_m)} at t = {s.min_zmp_margin_lipm_time_s:.3f} s"),
        ("feasible", "yes" if s.feasible else _b("no")),
        ("worst joint speed", f"{_joint(ws)} {ws['value_rad_s']:.2f} of {ws['limit_rad_s']:.2f} rad/s "
                              f"({ws['ratio'] * 100:.0f} %) at t = {ws['time_s']:.2f} s"),
        ("worst joint torque", f"{_joint(wt)} {wt['value_nm']:.1f} of {wt['available_nm']:.1f} N·m available "
                               f"({wt['ratio'] * 100:.0f} %) at t = {wt['time_s']:.2f} s"),
        ("double-support conflict", (_b("yes") + ", " if s.double_support_conflict else "no, ")
         + f"slip {_mm(s.max_double_support_slip_m)}"),
        ("min swing clearance", _mm(s.min_swing_clearance_m)),
        ("min foot distance", _mm(s.min_foot_distance_m) + (f" ({_b('collision')})" if s.foot_collision else "")),
        ("double support", f"{s.double_support_fraction * 100:.0f} % of the cycle"
         + {"instant": ", " + _b("the feet swap at one instant"),
            "flight": ", " + _b(f"flight {s.flight_fraction * 100:.0f} %")}.get(s.support_exchange, "")),
        ("speed", f"{s.forward_speed_m_s:.3f} m/s forward, {s.lateral_speed_m_s:.3f} m/s lateral, "
                  f"{s.turn_rate_rad_s:.3f} rad/s turn"),
        ("stride / period", f"{s.stride_length_m:.3f} m / {s.period_s:.2f} s"),
        ("power / energy per cycle", f"{s.total_power_w:.1f} W / {s.energy_per_cycle_j:.1f} J"),
    ]


def _table(head: list[str], rows: list[list[str]], numeric_from: int | None = None) -> str:
    def cells(tag, row):
        return "".join(f'<{tag}{" class=gd-num" if numeric_from is not None and i >= numeric_from else ""}>{c}</{tag}>'
                       for i, c in enumerate(row))
    return ('<table class="gd-table"><thead><tr>' + cells("th", head) + "</tr></thead><tbody>"
            + "".join(f"<tr>{cells('td', r)}</tr>" for r in rows) + "</tbody></table>")


def status_html(result: GaitResult | None, error: dict | None, compare: GaitResult | None = None,
                compare_label: str | None = None, analysis_ms: float | None = None, version: int | None = None,
                result_version: int | None = None) -> str:
    """The status panel: the error (located) first, then the verdict and its reasons, the
    summary table (side by side with the comparison set when there is one), the warnings."""
    out = ['<div class="gd-panel">']
    if error is not None:
        where = _where_error(error)
        out.append(f'<h3 style="color:{BAD}">✗ This set cannot be analysed</h3>'
                   f"<p>{html.escape(error.get('message', ''))}</p>"
                   + (f"<p><i>Where:</i> {html.escape(where)}</p>" if where else "")
                   + (f"<p><i>Showing the last good gait (version {result_version}).</i></p>" if result is not None else ""))
    if result is None:
        out.append("<p><i>No analysis yet.</i></p></div>")
        return "".join(out)
    s = result.summary
    if error is None:
        if s.ok:
            out.append(f'<h3 style="color:{GOOD}">✓ Stable and feasible</h3>')
        else:
            what = " and ".join(x for x in ("unstable" if not s.stable else "",
                                            "not feasible" if not s.feasible else "") if x) or "not ok"
            out.append(f'<h3 style="color:{BAD}">✗ {what.capitalize()}</h3>')
            out.append("<ul>" + "".join(f"<li>{html.escape(r)}</li>" for r in s.reasons) + "</ul>")
    rows = summary_rows(s)
    if compare is not None:
        crow = dict(summary_rows(compare.summary))
        out.append(_table(["", "current", html.escape(compare_label or "comparison")],
                          [[k, v, crow.get(k, "")] for k, v in rows]))
    else:
        out.append(_table(["", "current"], [[k, v] for k, v in rows]))
    if result.warnings:
        out.append("<p><b>Warnings</b></p><ul>" + "".join(
            f"<li>{'✗' if w.severity == 'error' else '⚠'} {html.escape(w.message)}</li>" for w in result.warnings)
            + "</ul>")
    if analysis_ms is not None:
        out.append(f'<p class="gd-small">analysis {analysis_ms:.1f} ms · version {version}</p>')
    out.append("</div>")
    return "".join(out)


def energy_html(result: GaitResult | None) -> str:
    """Table 7.1's layout: one leg's mean current, power and energy over the window."""
    if result is None:
        return '<div class="gd-panel"><p><i>No analysis yet.</i></p></div>'
    e = result.energy
    rows = [[r.joint.replace("_", " "), f"{r.current_a:.3f}", f"{r.power_w:.2f}", f"{r.energy_j:.1f}"] for r in e.rows]
    rows.append([_b("total"), _b(f"{e.total_current_a:.3f}"), _b(f"{e.total_power_w:.2f}"), _b(f"{e.total_energy_j:.1f}")])
    return ('<div class="gd-panel">'
            f"<p><b>Energy (Table 7.1 layout)</b>: one leg, {e.window_s:g} s at {e.supply_voltage_v:g} V</p>"
            + _table(["joint", "current [A]", "power [W]", "energy [J]"], rows, numeric_from=1)
            + f"<p>Mechanical power, both legs: {e.mechanical_power_w:.2f} W. The model is standby + |torque| / k_t "
            "per servo; compare proportions, not absolute values (README).</p></div>")


def top_view_svg(result: GaitResult | None, compare: GaitResult | None = None, width: int = 320) -> str:
    """Fig. 5.14 as SVG: footprints, COM and ZMP (LIPM and multi-mass) in the x-y plane,
    with equal axes (uPlot needs a sorted x axis, which a ZMP path is not)."""
    if result is None:
        return "<p><i>No analysis yet.</i></p>"
    pts = [result.com[:, :2], result.zmp_multimass, result.zmp_lipm] + [fp.corners for fp in result.footprints]
    if compare is not None:
        pts += [compare.zmp_multimass] + [fp.corners for fp in compare.footprints]
    allp = np.concatenate([p for p in pts if len(p)])
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    lo, hi = allp.min(axis=0) - 0.03, allp.max(axis=0) + 0.03
    span = hi - lo
    height = int(np.clip(width * span[0] / max(span[1], 1e-6), 120, 520))
    scale = min(width / span[1], height / span[0])

    # Screen: x_world up, y_world left (the robot walks up the page, as in a top view of Fig. 5.14).
    def xy(p):
        p = np.asarray(p, dtype=float)
        p = decimate(p[np.all(np.isfinite(p), axis=1)], 100)
        uv = np.stack([(hi[1] - p[:, 1]) * scale, (hi[0] - p[:, 0]) * scale], axis=1)
        return ("%.1f,%.1f " * len(uv) % tuple(uv.ravel().tolist()))[:-1]  # one C-level format

    el = [f'<svg xmlns="http://www.w3.org/2000/svg" class="gd-topview" width="100%" viewBox="0 0 {width} {height}" '
          f'style="background:#fff;border:1px solid #ddd;border-radius:4px">']
    if compare is not None:
        for fp in compare.footprints:
            el.append(f'<polygon points="{xy(fp.corners)}" fill="none" stroke="#aaa" stroke-dasharray="3 2"/>')
        el.append(f'<polyline points="{xy(compare.zmp_multimass)}" fill="none" stroke="#aaa" stroke-width="1.2"/>')
    for fp in result.footprints:
        c = _rgb(LEG_COLORS[fp.leg])
        el.append(f'<polygon points="{xy(fp.corners)}" fill="{c}" fill-opacity="0.15" stroke="{c}" stroke-width="1.2"/>')
    el.append(f'<polyline points="{xy(result.com[:, :2])}" fill="none" stroke="#f0961e" stroke-width="1.6"/>')
    el.append(f'<polyline points="{xy(result.zmp_lipm)}" fill="none" stroke="#9646c8" stroke-width="1.2" '
              'stroke-dasharray="4 2"/>')
    el.append(f'<polyline points="{xy(result.zmp_multimass)}" fill="none" stroke="#14a05a" stroke-width="1.6"/>')
    el.append("</svg>")
    legend = ('<div class="gd-legend"><span style="color:#f0961e">━ COM</span> '
              '<span style="color:#14a05a">━ ZMP multi-mass</span> <span style="color:#9646c8">┅ ZMP LIPM</span> '
              f'<span style="color:{_rgb(LEG_COLORS["right"])}">▭ right</span> '
              f'<span style="color:{_rgb(LEG_COLORS["left"])}">▭ left</span>'
              + (' <span style="color:#999">┅ comparison</span>' if compare is not None else "") + "</div>")
    return "".join(el) + legend


def _series(label: str, color: str, dash: bool = False, width: float = 1.5) -> uplot.Series:
    s: dict = {"label": label, "stroke": color, "width": width}
    if dash:
        s["dash"] = [4, 3]
    return s  # type: ignore[return-value]


def assign_data(handle, data: tuple) -> None:
    """``handle.data = data`` for a uPlot handle, without viser's per-array type casting
    (about 0.2 ms per chart in typing machinery); falls back to the public setter.

    float32 on the wire: the browser reads the arrays as typed arrays whatever their type, a
    plot needs no more than 7 digits, and the plots were two thirds of a redraw's bytes
    (40 of 63 kB, sent to every viewer on every change)."""
    data = tuple(np.ascontiguousarray(a, dtype=np.float32) for a in data)
    impl = getattr(handle, "_impl", None)
    queue = getattr(handle, "_queue_update", None)
    if impl is None or queue is None or not hasattr(impl, "props"):
        handle.data = data
        return
    impl.props.data = data
    queue("data", data)


class PlotsPanel:
    """uPlot charts against time: feet x / y / z (Figs. 4.9-4.11), joint angle, speed, torque."""

    AXES = (("x", "feet x [m]"), ("y", "feet y [m]"), ("z", "feet z [m]"))

    def __init__(self, gui: viser.GuiApi):
        t = np.array([0.0, 1.0])
        z = np.zeros(2)
        common = dict(scales={"x": {"time": False}}, aspect=2.0, legend={"show": True})
        feet_series = (_series("t [s]", "#000"), _series("right", _rgb(LEG_COLORS["right"])),
                       _series("left", _rgb(LEG_COLORS["left"])))
        self.feet = {a: gui.add_uplot((t, z, z), feet_series, title=title, **common) for a, title in self.AXES}
        self.leg = gui.add_dropdown("joints of leg", LEGS, initial_value="right",
                                    hint="which leg the joint plots show")
        jseries = (_series("t [s]", "#000"),) + tuple(_series(j.replace("_", " "), c) for j, c in zip(JOINTS, JOINT_COLORS))
        blank = (t,) + (z,) * 6
        self.angle = gui.add_uplot(blank, jseries, title="joint angle [deg]", **common)
        self.speed = gui.add_uplot(blank + (z, z), jseries + (_series("+limit (worst joint)", "#888", dash=True),
                                                              _series("-limit (worst joint)", "#888", dash=True)),
                                   title="joint speed [rad/s]", **common)
        self.torque = gui.add_uplot(blank + (z,), jseries + (_series("available (worst)", "#888", dash=True),),
                                    title="joint torque [N·m]", **common)

    def update(self, r: GaitResult) -> None:
        t = r.time_s
        for k, (a, _) in enumerate(self.AXES):  # relative to the walking frame, like Figs. 4.9-4.11
            assign_data(self.feet[a], (t, r.feet_in_walk[0, :, k], r.feet_in_walk[1, :, k]))
        li = LEGS.index(self.leg.value)
        assign_data(self.angle, (t,) + tuple(np.degrees(r.joint_angles[li, :, j]) for j in range(6)))
        ws, wt = r.summary.worst_joint_speed, r.summary.worst_joint_torque
        jt = JOINTS.index(wt["joint"])
        limit = np.full_like(t, ws["limit_rad_s"])
        assign_data(self.speed, (t,) + tuple(r.joint_velocities[li, :, j] for j in range(6)) + (limit, -limit))
        # the torque the worst joint's servos can give at its speed, on the side its torque is on
        lw = LEGS.index(wt["leg"])
        assign_data(self.torque, (t,) + tuple(r.joint_torques[li, :, j] for j in range(6)) + (
            r.available_torque[lw, :, jt] * np.where(r.joint_torques[lw, :, jt] < 0, -1.0, 1.0),))


class ReadoutPanels:
    """The text panels (HTML handles): the verdict line (top of the controls), the status
    table, the top view (SVG) and the energy table. A panel whose text did not change sends
    nothing."""

    def __init__(self, verdict: viser.GuiHtmlHandle, status: viser.GuiHtmlHandle,
                 top_view: viser.GuiHtmlHandle, energy: viser.GuiHtmlHandle,
                 physics_line: viser.GuiHtmlHandle | None = None, physics_status: viser.GuiHtmlHandle | None = None):
        self.verdict, self.status, self.top_view, self.energy = verdict, status, top_view, energy
        # elements of their own: a physics report changes them alone, not the analysis' panels
        self.physics_line, self.physics_status = physics_line, physics_status

    def update(self, state) -> None:
        r = state.result
        assign(self.verdict, "content", '<div class="gd-panel gd-verdict-line">'
               + verdict_line(r.summary if r is not None else None, state.error) + "</div>")
        assign(self.status, "content", status_html(r, state.error, state.compare, state.compare_label,
                                                   state.analysis_ms, state.version, state.result_version))
        assign(self.top_view, "content", top_view_svg(r, state.compare))
        assign(self.energy, "content", energy_html(r))

    def update_physics(self, state, physics: dict | None) -> None:
        """``physics``: the physics state's dict (``PhysicsState.to_dict``); the elements exist
        only when the server runs the physics worker."""
        from .physics_panel import physics_html, physics_line

        if self.physics_line is None:
            return
        analysable = state.error is None
        assign(self.physics_line, "content", '<div class="gd-panel gd-verdict-line">'
               + physics_line(physics, state.version, analysable) + "</div>")
        assign(self.physics_status, "content", physics_html(physics, state.version, analysable))
