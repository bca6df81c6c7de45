"""The robot panel: connect, pre-flight, push, start / stop / e-stop, and the live robot.

Left tab "Robot": the link (built-in simulated robot by default, or a bridge URL + token),
the pre-flight summary of the session's set against what the robot walks (fields that
change, ZMP margin, worst joint speed and torque against the servos, the bridge's last
verdict), the command buttons and recording. Right tab "Robot": commanded vs measured angle
of a chosen joint and the measured currents over the last seconds, and the measured energy
table beside the predicted one (Table 7.1 layout). In the scene: the measured legs (forward
kinematics of the measured joint angles) and the measured centre of pressure, drawn on the
predicted robot at the animation's current sample.

Its own thread refreshes it at ``REFRESH_HZ`` (text and plots) so the robot's telemetry
never competes with the gait redraws of the render thread; it only touches its own handles.
Button callbacks call the :class:`~gaitdeck.server.robot_link.RobotLink` and show errors in
the panel (never an exception in viser's pool).

The text panels are HTML (``gui.add_html``, the ``gd-panel`` classes of ``web_assets``), as the
gait panels are (see ``panels.py``), and a handle is only sent when its text changed. viser
puts the HTML into every page as it is (``innerHTML``), and much of the text comes from the
bridge, which may be a remote machine (its reasons, versions, fault messages, operator
names), or from the user (the URL): every such string goes through :func:`html.escape`.
"""

from __future__ import annotations

import html
import logging
import math
import threading

import numpy as np
import viser

from ...gait.analysis import robot_model
from ...hardware.safety import describe_changes
from ...kinematics.profile import JOINTS, LEGS
from ...kinematics.robot_model import leg_frames_in_world
from .panels import BAD, GOOD, WARN, _b, _series, _table, assign_data

log = logging.getLogger("gaitdeck.dashboard.robot")
REFRESH_HZ = 5.0
PLOT_WINDOW_S = 10.0
#: a bus backend reads the joints in rotation (a joint every 4-5 ticks, its current maybe every few
#: rounds): the plots draw a line through the readings across gaps up to this long; a longer one
#: (a servo that stopped answering) stays a gap [s]
PLOT_MAX_GAP_S = 0.5
EVENTS_SHOWN = 8
MEASURED_COLOR = (20, 20, 20)
COP_COLOR = (240, 160, 0)


class RobotPanel:
    def __init__(self, dashboard, gui: viser.GuiApi):
        self.dashboard = dashboard
        self.ctx = dashboard.ctx
        self.gui = gui
        self.status = gui.add_html(status_html({"connected": False}))
        with gui.add_folder("Link", expand_by_default=False):
            self.url = gui.add_text("bridge URL", "", hint="ws://HOST:PORT of a bridge; empty: the built-in simulated robot")
            self.token = gui.add_text("token", "", hint="the bridge's token (its token file)")
            self.connect_button = gui.add_button("Connect", icon=viser.Icon.PLUG)
        self.preflight = gui.add_html("")
        self.push_button = gui.add_button("Push this set to the robot", icon=viser.Icon.UPLOAD, color="blue")
        self.start_button = gui.add_button("Start", icon=viser.Icon.PLAYER_PLAY, color="green")
        self.stop_button = gui.add_button("Stop (finish the cycle, stand)", icon=viser.Icon.PLAYER_STOP)
        self.estop_button = gui.add_button("E-STOP", icon=viser.Icon.HAND_STOP, color="red")
        self.reset_button = gui.add_button("Reset (after e-stop, fault or fall)", icon=viser.Icon.REFRESH)
        with gui.add_folder("Disturbance (physics)", expand_by_default=False):
            self.impulse = gui.add_slider("lateral impulse [N·s]", min=-40.0, max=40.0, step=1.0, initial_value=15.0,
                                          hint="impulse on the torso along +y (left), as in Fig. 7.15")
            self.disturb_button = gui.add_button("Push the robot", icon=viser.Icon.ARROW_BIG_RIGHT)
        with gui.add_folder("Recording", expand_by_default=False):
            self.record = gui.add_checkbox("record telemetry to MCAP", False)
            self.recording_link = gui.add_html("")
        self.message = gui.add_html("")
        self.happenings = gui.add_html("")
        self.connect_button.on_click(lambda e: self._do(self._connect))
        self.push_button.on_click(lambda e: self._do(self._push))
        self.start_button.on_click(lambda e: self._do(self._robot().start))
        self.stop_button.on_click(lambda e: self._do(self._robot().stop))
        self.estop_button.on_click(lambda e: self._do(self._robot().estop))
        self.reset_button.on_click(lambda e: self._do(self._robot().reset))
        self.disturb_button.on_click(lambda e: self._do(lambda: self._robot().disturb((0.0, float(self.impulse.value), 0.0))))
        self.record.on_update(self._on_record)
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_text: dict = {}
        self._text_lock = threading.Lock()

    def build_plots(self, gui: viser.GuiApi) -> None:
        """The right-hand tab: commanded vs measured, currents, energy."""
        t, z = np.array([0.0, 1.0]), np.zeros(2)
        common = dict(scales={"x": {"time": False}}, aspect=2.0, legend={"show": True})
        self.joint = gui.add_dropdown("joint", [f"{leg} {j}" for leg in LEGS for j in JOINTS], initial_value="right knee")
        self.tracking = gui.add_uplot((t, z, z), (_series("t [s]", "#000"), _series("commanded", "#1d6ec8"),
                                                  _series("measured", "#dc463c")),
                                      title="joint angle [deg]: commanded vs measured", **common)
        self.current = gui.add_uplot((t,) + (z,) * 6, (_series("t [s]", "#000"),) + tuple(
            _series(j.replace("_", " "), c) for j, c in zip(JOINTS, ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728",
                                                                     "#9467bd", "#8c564b"))),
            title="measured current, chosen leg [A]", **common)
        self.energy = gui.add_html("")

    # ------------------------------------------------------------------ life cycle
    def start(self) -> None:
        robot = self.ctx.robot
        if robot is not None:
            robot.add_listener(lambda msg: self._wake.set() if msg.get("type") != "telemetry" else None)
        self._thread = threading.Thread(target=self._loop, name="gaitdeck-robot-panel", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=3.0)

    # ------------------------------------------------------------------ actions (viser's pool)
    def _robot(self):
        return self.ctx.robot_link()

    def _do(self, fn) -> None:
        """Run a button's action; the HTML it returns (or its error) goes to the message."""
        try:
            out = fn()
            self._set(self.message, out if isinstance(out, str) else "")
        except Exception as e:  # noqa: BLE001 - shown in the panel, never raised into viser
            reasons = getattr(e, "reasons", None) or []
            self._set(self.message, message_html(getattr(e, "message", str(e)), reasons))
        self._wake.set()

    def _connect(self) -> None:
        url = self.url.value.strip()
        if url:
            self._robot().connect(url, self.token.value.strip())
        else:
            self._robot().start_builtin("physics")

    def _push(self) -> str:
        return verdict_html(self._robot().push(self.dashboard.session.params))

    def _on_record(self, event) -> None:
        if event.client is None:
            return
        self._do(lambda: self._robot().start_recording() if self.record.value else self._robot().stop_recording())

    # ------------------------------------------------------------------ refresh (own thread)
    def _loop(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(1.0 / REFRESH_HZ)
            self._wake.clear()
            if self._stop.is_set():
                return
            try:
                self.refresh()
            except Exception:  # noqa: BLE001 - a drawing bug must not stop the panel
                log.exception("robot panel refresh failed")

    def _set(self, handle, text: str) -> None:
        """``handle.content = text`` unless it shows that already (written from the refresh
        thread and from viser's pool)."""
        with self._text_lock:
            if self._last_text.get(id(handle)) != text:
                self._last_text[id(handle)] = text
                handle.content = text

    def refresh(self) -> None:
        robot = self.ctx.robot
        server = self.dashboard.server
        if server is None:
            return
        st = robot.status() if robot is not None else {"connected": False}
        with server.atomic():
            self._set(self.status, status_html(st))
            self._set(self.preflight, self._preflight(robot, st))
            self._set(self.recording_link, recording_html(st.get("recording"), st.get("last_recording")))
            self._set(self.happenings, events_html(st.get("events") if st.get("connected") else None))
            if robot is not None and robot.connected:
                self._plots(robot)
                self._overlay(robot)

    def _preflight(self, robot, st: dict) -> str:
        """The pre-flight of the session's set against what the robot walks."""
        verdict = robot.last_verdict if robot is not None else None
        base = robot.last_pushed_params if verdict and verdict.get("type") == "accepted" else None
        bridge = (st.get("bridge") or {}) if st.get("connected") else None
        return preflight_html(self.dashboard.session.state(), base, bridge, verdict)

    def _plots(self, robot) -> None:
        samples = robot.telemetry(PLOT_WINDOW_S)
        if len(samples) < 2:
            return
        leg_name, joint_name = self.joint.value.split(" ")
        tracking, current = plot_data(samples, LEGS.index(leg_name), JOINTS.index(joint_name))
        assign_data(self.tracking, tracking)
        assign_data(self.current, current)
        self._set(self.energy, energy_comparison_html(self.dashboard.session.state().result, robot.measured_energy()))

    def _overlay(self, robot) -> None:
        """The measured legs on the predicted pelvis of the current sample, and the COP."""
        scene = self.dashboard.scene
        r = scene.result
        samples = robot.telemetry(0.0)
        if r is None or not samples or samples[-1].get("measured_rad") is None:
            return
        s = samples[-1]
        if s.get("state") != "walking":  # a standing robot hung on the walking animation's pelvis misleads
            if hasattr(self, "_legs") and self._legs.visible:
                self._legs.visible = False
                self._cop.visible = False
            return
        q = np.array([[np.nan if v is None else v for v in leg] for leg in s["measured_rad"]], dtype=float)
        if not np.all(np.isfinite(q)):
            return
        model = robot_model(self.ctx.profile)
        frames = model.leg_frames(q[:, None, :])[:, 0]  # (2, 8, 4, 4) in the hip frames
        pelvis = r.pelvis_in_world[self.dashboard._sample % len(r.time_s)]
        pts = []
        for world in leg_frames_in_world(pelvis[None], frames[:, None], self.ctx.profile.hip_origins_m)[:, 0, :, :3, 3]:
            pts.append(np.stack([world[:-1], world[1:]], axis=1))
        seg = np.concatenate(pts).astype(np.float32)
        if not hasattr(self, "_legs"):
            self._legs = self.dashboard.server.scene.add_line_segments(
                "/gaitdeck/robot_measured/legs", seg, colors=MEASURED_COLOR, thickness=0.012)
            self._cop = self.dashboard.server.scene.add_icosphere("/gaitdeck/robot_measured/cop", radius=0.015,
                                                                  color=COP_COLOR, subdivisions=1, visible=False)
        else:
            self._legs.points = seg
            if not self._legs.visible:
                self._legs.visible = True
        cop, torso, quat = s.get("cop_m"), s.get("torso_position_m"), s.get("torso_quat_wxyz")
        if cop is not None and torso is not None and quat is not None and None not in cop:
            # COP relative to the measured torso's ground projection, placed under the predicted pelvis
            w, x, y, z = quat
            yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
            d = np.array(cop) - np.array(torso[:2])
            c, sn = np.cos(-yaw), np.sin(-yaw)
            local = np.array([c * d[0] - sn * d[1], sn * d[0] + c * d[1], 0.0])
            self._cop.position = tuple(pelvis[:3, :3] @ local * np.array([1, 1, 0]) + np.array([pelvis[0, 3], pelvis[1, 3], 0.003]))
            self._cop.visible = True
        else:
            self._cop.visible = False


# ---------------------------------------------------------------------- the plots

def through_readings(t_s: np.ndarray, y: np.ndarray, max_gap_s: float = PLOT_MAX_GAP_S) -> np.ndarray:
    """``y`` with the samples between two readings (NaN: not read that tick) on the straight line
    between them, where they are at most ``max_gap_s`` apart; NaN elsewhere (before the first
    reading, after the last, inside a longer gap). A line chart draws that line anyway, but
    only between neighbouring points: a joint read every 4th tick was a row of lone dots."""
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(y)
    if ok.sum() < 2:
        return y
    tk, yk = t_s[ok], y[ok]
    nxt = np.searchsorted(tk, t_s, side="right")  # the first reading after each sample
    inside = (nxt > 0) & (nxt < len(tk))
    lo, hi = tk[np.clip(nxt - 1, 0, len(tk) - 1)], tk[np.clip(nxt, 0, len(tk) - 1)]
    line = np.where(inside & (hi - lo <= max_gap_s), np.interp(t_s, tk, yk), np.nan)
    return np.where(ok, y, line)


def plot_data(samples: list[dict], li: int, ji: int) -> tuple[tuple, tuple]:
    """The two plots' columns from telemetry samples (as they come from the bridge: any value may
    be null): time [s] relative to the latest sample; commanded and measured angle of joint
    (li, ji) [deg]; the chosen leg's six measured currents [A]."""
    t = np.array([s["t"] for s in samples], dtype=float)
    goal = np.array([s["goal_rad"][li][ji] for s in samples], dtype=float)
    meas = np.array([np.nan if s["measured_rad"] is None or s["measured_rad"][li][ji] is None
                     else s["measured_rad"][li][ji] for s in samples], dtype=float)
    cur = np.array([[np.nan if c is None else c for c in (s["current_a"] or [[None] * 6] * 2)[li]]
                    for s in samples], dtype=float)
    rel = t - t[-1]
    return ((rel, np.degrees(goal), np.degrees(through_readings(t, meas))),
            (rel,) + tuple(through_readings(t, cur[:, j]) for j in range(6)))


# ---------------------------------------------------------------------- the text panels (HTML)
# Every string from the bridge or the user goes through _e; numbers through _num (a remote
# bridge's status is not trusted to hold numbers where numbers belong).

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
        return (f'<div class="gd-panel gd-robot-verdict" data-verdict="accepted"><p>'
                f'<b style="color:{GOOD}">✓ {version} accepted</b>' + (f": applies {_e(applies)}" if applies else "")
                + ".</p></div>")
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


def preflight_html(state, base=None, bridge: dict | None = None, verdict: dict | None = None) -> str:
    """Pre-flight of the session's set (``state``: a SessionState): its ZMP margin against the
    bridge's minimum, worst joint speed and torque, the fields that differ from ``base`` (the
    last accepted push), what the robot walks (``bridge``: its status, None when not
    connected) and the bridge's last verdict. A margin below the bridge's minimum is a sure
    refusal even when the session's own threshold passes it."""
    r = state.result
    if state.error is not None or r is None:
        return ('<div class="gd-panel gd-preflight" data-ok="false"><p><b>Pre-flight:</b> '
                f'<span style="color:{BAD}">the current set cannot be analysed; it would be refused.</span></p></div>')
    s = r.summary
    ws, wt = s.worst_joint_speed, s.worst_joint_torque
    minimum = bridge_min_margin_m(bridge)
    below = minimum is not None and s.min_zmp_margin_m < minimum
    good = s.ok and not below
    ok = (f'<span style="color:{GOOD}">✓ OK</span>' if good
          else f'<span style="color:{BAD}">✗ NOT OK: the bridge will refuse it</span>')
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
