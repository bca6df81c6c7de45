"""The live dashboard: viser's scene and GUI bound to the shared tuning session.

Threads:

* viser's event loop (its own thread) receives browser messages; plain ``def`` callbacks
  run on viser's thread pool and only *edit the session* (thread-safe, latest wins);
* the session's analysis worker calls :meth:`Dashboard._on_state` after each analysis,
  which only stores the state and wakes the render thread;
* one render thread owns every viser handle after start-up: it redraws the newest state
  in one ``server.atomic()`` batch (at most ``max_redraw_hz``; states arriving faster
  coalesce, the newest wins), writes the server's values back to every browser's GUI,
  and animates the robot along the cycle at ``frame_rate_hz``.
"""

from __future__ import annotations

import collections
import contextlib
import io
import logging
import threading
import time

import viser

from ...gait.analysis import GaitResult
from .. import security
from ..security import guard_viser
from . import page
from .controls import EDIT_GRACE_S, ParamControls
from .session_controls import PlaybackControls, SessionControls, ViewControls
from .files_panel import FilesPanel
from .panels import PlotsPanel, ReadoutPanels
from .robot_panel import RobotPanel
from .scene import SceneView

log = logging.getLogger("gaitdeck.dashboard")
SOURCES_REFRESH_S = 10.0  # how often the preset / compare pickers re-read the saved sets


@contextlib.contextmanager
def _quiet():
    """viser prints a banner with its own URL and "Server stopped"; the user's one URL is
    the FastAPI one, so keep viser's out of the terminal."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield


class Dashboard:
    """The viser dashboard of one ``gaitdeck serve`` process.

    ``host`` is where the browser reaches the app. viser listens on 127.0.0.1 and answers
    only the app's ``/viser`` proxy (the page talks to ``/viser`` on the app's own port).
    ``viser_port=0`` picks a free port (read it from :attr:`viser_port`). ``autoplay``
    starts the walking animation.
    """

    def __init__(self, ctx, host: str = "127.0.0.1", viser_port: int = 0, *,
                 autoplay: bool = True, frame_rate_hz: float = 30.0, max_redraw_hz: float = 60.0):
        self.ctx = ctx
        self.session = ctx.session
        self.host = host
        self.autoplay = autoplay
        self.frame_interval_s = 1.0 / frame_rate_hz
        self.redraw_interval_s = 1.0 / max_redraw_hz
        self._requested_port = viser_port
        self.server: viser.ViserServer | None = None
        self._cond = threading.Condition()
        self._pending = None  # newest SessionState not drawn yet
        self._view_dirty = False
        self._physics_dirty = False  # a physics report landed: the physics readouts and paths only
        self._stopping = False
        self._thread: threading.Thread | None = None
        self._unsubscribe = None
        self._state = None  # last drawn SessionState
        self.drawn_version = 0
        self._t_s = 0.0  # animation time in the cycle [s]
        self._sample = 0
        self._resync_at: float | None = None
        self.redraw_count = 0
        self._refresh_sources = False
        self._edits: dict[int, float] = {}  # version -> perf_counter() when the browser edit arrived
        self._edits_lock = threading.Lock()
        self.redraws: collections.deque = collections.deque(maxlen=2000)  # metrics of each redraw

    # --- the interface the app uses --------------------------------------------------------
    @property
    def viser_port(self) -> int | None:
        return self.server.get_port() if self.server is not None else None

    @property
    def url(self) -> str | None:
        """viser's own address, for the proxy only (the dashboard page is the FastAPI app's ``/``)."""
        port = self.viser_port
        return None if port is None else f"http://127.0.0.1:{port}/"

    def mount(self, app) -> None:
        """Serve the dashboard page, the websocket proxy and the static files from ``app``."""
        page.mount(app, self)

    def start(self) -> None:
        if self.server is not None:
            return
        guard_viser()
        guarded_before = security.guarded_servers
        with _quiet():
            server = viser.ViserServer(host="127.0.0.1", port=self._requested_port, label="gaitdeck", verbose=False)
        if security.guarded_servers == guarded_before:  # fail closed: an unguarded port would be open to pages
            server.stop()
            raise RuntimeError("viser's websocket server started without gaitdeck's proxy check (a viser version "
                               "whose server start this gaitdeck does not know); refusing to serve it")
        self.server = server
        server.gui.configure_theme(show_share_button=False, show_logo=False, control_width="large",
                                   brand_color=(29, 110, 200))
        server.initial_camera.position = (0.95, -1.2, 1.3)
        server.initial_camera.look_at = (0.14, 0.06, 0.3)
        server.initial_camera.up = (0.0, 0.0, 1.0)
        state = self.session.state()
        if state.result is None and state.error is None:
            with contextlib.suppress(TimeoutError):
                state = self.session.wait_for(state.version, timeout=10.0)
        self._build(server, state)
        server.on_client_connect(self._on_connect)
        self._redraw(state)
        self._unsubscribe = self.session.subscribe(self._on_state)
        if self.ctx.physics is not None:
            self._physics_unsubscribe = self.ctx.physics.subscribe(self.physics_changed)
        with self._cond:
            self._stopping = False
        self._thread = threading.Thread(target=self._loop, name="gaitdeck-dashboard", daemon=True)
        self._thread.start()
        self.robot_panel.start()
        # a change that landed between the first draw and the subscription
        if self.session.state().version != state.version:
            self._on_state(self.session.state())

    def stop(self) -> None:
        if self.server is None:
            return
        if self._unsubscribe is not None:
            self._unsubscribe()
            self._unsubscribe = None
        if getattr(self, "_physics_unsubscribe", None) is not None:
            self._physics_unsubscribe()
            self._physics_unsubscribe = None
        self.robot_panel.stop()
        self.controls.close()
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        with _quiet():
            self.server.stop()
        self.server = None

    # --- building the GUI ------------------------------------------------------------------
    def _build(self, server: viser.ViserServer, state) -> None:
        gui = server.gui
        self.scene = SceneView(server, self.ctx.profile)
        self.verdict = gui.add_html('<div class="gd-panel gd-verdict-line">… analysing</div>')
        physics_line = gui.add_html("") if self.ctx.physics is not None else None
        tabs = gui.add_tab_group()
        with tabs.add_tab("Gait", viser.Icon.WALK):
            with gui.add_folder("Session"):
                self.session_controls = SessionControls(gui, self.session, getattr(self.ctx, "store", None))
            self.controls = ParamControls(gui, self.session, on_edit=self._on_edit, on_refused=self._request_resync)
        with tabs.add_tab("View", viser.Icon.EYE):
            period = state.params.period_s
            self.playback = PlaybackControls(gui, period, self.autoplay, self._wake_view)
            self.view = ViewControls(gui, self.scene.layers, self._wake_view)
        with tabs.add_tab("Robot", viser.Icon.ROBOT):
            self.robot_panel = RobotPanel(self, gui)
        with tabs.add_tab("Files", viser.Icon.FILES):
            self.files_panel = FilesPanel(self.ctx, gui, on_sets_changed=lambda: self._on_connect(None))
        gui.main_panel.dock_left()
        gui.main_panel.set_width(380)

        panel = gui.add_panel()
        with panel.add_tab("Status", viser.Icon.HEART_RATE_MONITOR):
            status = gui.add_html('<div class="gd-panel"><p><i>No analysis yet.</i></p></div>')
            physics_status = gui.add_html("") if self.ctx.physics is not None else None
        with panel.add_tab("Plots", viser.Icon.CHART_LINE):
            self.plots = PlotsPanel(gui)
        with panel.add_tab("Top view", viser.Icon.SHOE):
            top = gui.add_html("")
        with panel.add_tab("Energy", viser.Icon.BOLT):
            energy = gui.add_html("")
        with panel.add_tab("Robot", viser.Icon.ROBOT):
            self.robot_panel.build_plots(gui)
        panel.dock_right()
        panel.set_width(430)
        self.panel = panel
        self.readouts = ReadoutPanels(self.verdict, status, top, energy, physics_line, physics_status)
        self.plots.leg.on_update(lambda e: self._wake_view())

    # --- inputs from other threads -----------------------------------------------------------
    def robot_changed(self) -> None:
        """The robot link's state changed (its receiver thread): refresh the robot panel."""
        panel = getattr(self, "robot_panel", None)
        if panel is not None:
            panel._wake.set()

    def physics_changed(self, _state=None) -> None:
        """The physics worker reported (its callback thread): redraw the physics readouts and
        paths (not the scene and plots, which the report does not change)."""
        with self._cond:
            self._physics_dirty = True
            self._cond.notify_all()

    def _on_state(self, state) -> None:
        """Session listener (analysis worker thread): keep only the newest state."""
        with self._cond:
            self._pending = state
            self._cond.notify_all()

    def _on_edit(self, path: str, version: int, t_in: float) -> None:
        if self.ctx.physics is not None:
            self.ctx.physics.ui_busy()  # the physics worker waits while the change is drawn
        with self._edits_lock:
            self._edits.setdefault(version, t_in)

    def _request_resync(self) -> None:
        """Write the server's values back once the refused edit's grace is over."""
        with self._cond:
            self._resync_at = time.monotonic() + EDIT_GRACE_S
            self._cond.notify_all()

    def _wake_view(self) -> None:
        with self._cond:
            self._view_dirty = True
            self._cond.notify_all()

    def _on_connect(self, client) -> None:
        with self._cond:
            self._refresh_sources = True
            self._cond.notify_all()

    # --- the render thread ---------------------------------------------------------------------
    def _loop(self) -> None:
        last_redraw = 0.0
        next_refresh = time.monotonic() + SOURCES_REFRESH_S
        next_frame = time.monotonic()
        last_tick = time.monotonic()
        while True:
            with self._cond:
                while True:
                    if self._stopping:
                        return
                    now = time.monotonic()
                    timeouts = []
                    if self._pending is not None or self._view_dirty or self._refresh_sources or self._physics_dirty:
                        wait = last_redraw + self.redraw_interval_s - now
                        if wait <= 0:
                            break
                        timeouts.append(wait)
                    if self.playback.scrubbed_to is not None:
                        break
                    if self.playback.playing.value:
                        if next_frame <= now:
                            break
                        timeouts.append(next_frame - now)
                    if self._resync_at is not None:
                        if self._resync_at <= now:
                            break
                        timeouts.append(self._resync_at - now)
                    if next_refresh <= now:
                        self._refresh_sources = True
                        next_refresh = now + SOURCES_REFRESH_S
                        continue
                    timeouts.append(next_refresh - now)
                    self._cond.wait(min(timeouts))
                state, self._pending = self._pending, None
                view, self._view_dirty = self._view_dirty, False
                physics, self._physics_dirty = self._physics_dirty, False
                refresh, self._refresh_sources = self._refresh_sources, False
            try:
                now = time.monotonic()
                if refresh:
                    self.session_controls.refresh_sources()
                    self.files_panel.refresh_sources()
                if state is not None or view:
                    self._redraw(state or self._state)
                    last_redraw = time.monotonic()
                elif physics and self._state is not None:
                    self._draw_physics(self._state)
                if self._resync_at is not None and self._resync_at <= now:
                    self._resync_at = None
                    if self.controls.sync(self.session.params):
                        self._resync_at = now + EDIT_GRACE_S
                self._animate(now, now - last_tick)
                last_tick = now
                if next_frame <= now:
                    next_frame = max(next_frame + self.frame_interval_s, now)
            except Exception:  # a drawing bug must not freeze the dashboard
                log.exception("dashboard redraw failed")

    def _animate(self, now: float, dt: float) -> None:
        r: GaitResult | None = self.scene.result
        if r is None:
            return
        period, n = r.params.period_s, len(r.time_s)
        scrub = self.playback.scrubbed_to
        if scrub is not None:
            self.playback.scrubbed_to = None
            self._t_s = scrub % period
        elif self.playback.playing.value:
            self._t_s = (self._t_s + dt * float(self.playback.speed.value)) % period
        else:
            return
        sample = int(round(self._t_s / r.dt_s)) % n
        with self.server.atomic():
            if sample != self._sample:
                self._sample = sample
                self.scene.show_sample(sample)
            if scrub is None:
                self.playback.show_time(self._t_s)

    def _redraw(self, state) -> None:
        """Draw ``state`` in one batch: scene, plots, status, and the GUI values."""
        if state is None:
            return
        if self.ctx.physics is not None:
            self.ctx.physics.ui_busy()
        t0 = time.perf_counter()
        r = state.result
        with self.server.atomic():
            if r is not None:
                period = r.params.period_s
                self._t_s %= period
                self._sample = int(round(self._t_s / r.dt_s)) % len(r.time_s)
                self.scene.draw(r, state.compare, state.error, self._sample)
                self.plots.update(r)
                self.playback.set_period(period)
            self.readouts.update(state)
            self._physics_parts(state)
            pending = self.controls.sync(state.params)
            self.session_controls.sync(state)
            self.files_panel.sync(state)
        self.server.flush()
        t1 = time.perf_counter()
        if pending and self._resync_at is None:
            self._resync_at = time.monotonic() + EDIT_GRACE_S
        self._state = state
        with self._edits_lock:
            done = [v for v in self._edits if v <= state.version]
            edits = [self._edits.pop(v) for v in done]
        with self._cond:
            self.redraws.append({"version": state.version, "draw_ms": (t1 - t0) * 1000, "analysis_ms": state.analysis_ms,
                                 "edit_to_drawn_ms": [(t1 - t) * 1000 for t in edits], "t": t1})
            self.redraw_count += 1
            self.drawn_version = max(self.drawn_version, state.version)
            self._cond.notify_all()

    def _physics_parts(self, state) -> None:
        """(inside atomic()) the readouts with the physics of ``state``'s version, and its paths."""
        if self.ctx.physics is None:
            return
        physics = self.ctx.physics.state().to_dict()
        self.readouts.update_physics(state, physics)
        self.scene.draw_physics(physics["report"] if physics.get("version") == state.version else None)

    def _draw_physics(self, state) -> None:
        """A physics report landed: only the readouts and the measured paths change."""
        with self.server.atomic():
            self._physics_parts(state)
        self.server.flush()

    # --- for tests and the benchmark -------------------------------------------------------------
    def wait_redraw_count(self, count: int, timeout: float = 5.0) -> dict:
        """Block until ``count`` redraws were sent; returns the newest's metrics."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self.redraw_count < count:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"no redraw within {timeout} s")
                self._cond.wait(left)
            return self.redraws[-1]

    def wait_drawn(self, version: int, timeout: float = 5.0) -> None:
        """Block until the state of ``version`` (or a later one) is drawn: scene and panels."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self.drawn_version < version:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"version {version} not drawn within {timeout} s (drawn: {self.drawn_version})")
                self._cond.wait(left)
