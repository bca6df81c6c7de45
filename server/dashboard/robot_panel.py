"""The robot panel: connect, pre-flight, push, start / stop / e-stop, and the live robot.

The panel's HTML is made in :mod:`.robot_html`.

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
gait panels are (see ``panels.py``), and a handle is only sent when its text changed.
"""

from __future__ import annotations

import logging
import threading

import numpy as np
import viser

from ...gait.analysis import robot_model
from ...kinematics.profile import JOINTS, LEGS
from ...kinematics.robot_model import leg_frames_in_world
from .panels import _series, assign_data
from .robot_html import (energy_comparison_html, events_html, message_html, preflight_html, recording_html,
                         status_html, verdict_html)

log = logging.getLogger("gaitdeck.dashboard.robot")
REFRESH_HZ = 5.0
PLOT_WINDOW_S = 10.0
#: a bus backend reads the joints in rotation (a joint every 4-5 ticks, its current maybe every few
#: rounds): the plots draw a line through the readings across gaps up to this long; a longer one
#: (a servo that stopped answering) stays a gap [s]
PLOT_MAX_GAP_S = 0.5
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
        state = self.dashboard.session.state()
        physics = None
        service = self.dashboard.ctx.physics
        if service is not None:
            ps = service.state()
            physics = ps.report if ps.version == state.version else None
        return preflight_html(state, base, bridge, verdict, physics)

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
