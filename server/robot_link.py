"""The dashboard's side of the robot: one link to a bridge, its telemetry and recordings.

``gaitdeck serve`` starts a simulated bridge by default, in a child process of its own
(:mod:`.builtin_bridge`: the MuJoCo physics backend, on 127.0.0.1 with a fresh token) and talks
to it through the same client as to a remote bridge (``--robot ws://HOST:PORT``), so the
built-in robot exercises the very protocol, validation, lease and watchdog a real robot does.
The client's WebSocket lives in a link process (``BridgeClient(link=True)``, see
:mod:`gaitdeck.hardware.link`): the operator's heartbeats never wait for this interpreter.

The link keeps the last ``TELEMETRY_WINDOW_S`` of telemetry for the robot panel (commanded vs
measured joints, current, the measured energy table), records it to MCAP on request, and
pushes the session's parameter set with a pre-flight summary (what changes, ZMP margin,
limits) from the local analysis beside the bridge's own verdict.

When the link drops (the network, a bridge restarted) it reconnects by itself with the same
URL and token, every ``RECONNECT_DELAYS_S`` (the last repeated) until it is back, the bridge
refuses the token, or someone connects or disconnects. It comes back as an observer: the lease
is taken by the next command, so the robot the watchdog stood stays standing until then. A
recording running when the link went is finished on reconnecting (the samples' clock is the
bridge's, and a restarted bridge starts it again). Messages from a link that was replaced or
closed are ignored.
"""

from __future__ import annotations

import logging
import math
import itertools
import threading
import time
from collections import deque
from pathlib import Path
from typing import Callable

import numpy as np

from ..gait.params import GaitParams
from ..hardware.client import BridgeClient, BridgeError, bridge_url_problem
from ..hardware.replies import sample_problem
from ..kinematics.errors import GaitdeckError
from ..kinematics.profile import JOINTS, RobotProfile

TELEMETRY_WINDOW_S = 30.0
ENERGY_WINDOW_S = 9.0  # Table 7.1 integrates 9 s
#: waits before each reconnection attempt after the link is lost [s]; the last one repeats
log = logging.getLogger("gaitdeck.robot_link")

RECONNECT_DELAYS_S = (0.5, 1.0, 2.0, 5.0)


class RobotLinkError(GaitdeckError):
    """A robot call that cannot be done now: ``kind`` is not_connected, refused (the set fails
    the bridge's checks), state (the robot's state does not allow it now: a start with nothing
    pushed, during an e-stop / fault / fall, while stopping; a push during one), lease, link,
    bad_url or not_recorded; ``reasons`` lists why (the bridge's verdict for a refused push)."""

    def __init__(self, kind: str, message: str, reasons: list[str] | None = None, field: str = "", detail=None):
        super().__init__(message)
        self.kind, self.message, self.reasons, self.field, self.detail = kind, message, reasons or [], field, detail




def live_bridge_status(bridge: dict, sample: dict | None) -> dict:
    """The bridge's status with what moves every tick taken from the latest telemetry sample.

    The bridge sends its status on every state change only (and answers a status call), so
    while the robot walks its ``phase``, ``time_s`` and ``ramp`` stood where the last event
    left them (``phase`` 4.00: the end of the start's two ramps). A sample at least as new as
    the status (the same engine clock) replaces them: ``phase`` is where in the cycle [0, 1),
    ``cycles`` the cycles walked since the start (the sample's phase; a bridge before 0.5 sent
    that as ``phase``, so it is folded into [0, 1) here too)."""
    out = dict(bridge)
    t_status = out.get("time_s")
    if sample is not None and (not isinstance(t_status, (int, float)) or sample["t"] >= t_status):
        out["time_s"], out["ramp"] = sample["t"], sample.get("ramp")
        if sample.get("phase") is not None:
            out["cycles"] = sample["phase"]
            out["phase"] = sample["phase"]
    phase = out.get("phase")
    if isinstance(phase, (int, float)) and not isinstance(phase, bool) and math.isfinite(phase):
        out.setdefault("cycles", phase)
        out["phase"] = phase % 1.0
    return out


class RobotLink:
    def __init__(self, profile: RobotProfile, data_dir: Path, on_change: Callable[[], None] | None = None):
        self.profile = profile
        self.data_dir = Path(data_dir)
        self.on_change = on_change or (lambda: None)
        self._lock = threading.RLock()
        self.client: BridgeClient | None = None
        self.builtin = None  # the built-in robot's child process (builtin_bridge.BuiltinBridge), if any
        self.url: str | None = None
        self.error: str | None = None
        self.samples: deque = deque(maxlen=int(TELEMETRY_WINDOW_S * 100 * 1.2))
        self.events: deque = deque(maxlen=200)
        self.loop: dict = {}
        self.last_verdict: dict | None = None
        self.last_pushed_params: GaitParams | None = None
        self.pushed_versions: list[str] = []
        self._versions = itertools.count(1)
        self._recorder = None
        self.last_recording: Path | None = None
        self._listeners: list[Callable[[dict], None]] = []
        self._token: str | None = None  # of the current link, for reconnecting
        self._reconnect_stop: threading.Event | None = None
        self.reconnecting = False
        self.bad_samples = 0  # malformed telemetry samples dropped (see replies.sample_problem)
        self._boot_id: str | None = None  # of the bridge the link is to (its status' boot_id)
        self.bad_sample_reason: str | None = None
        self.reconnects = 0  # links re-established by themselves

    # ------------------------------------------------------------------ connect
    def start_builtin(self, backend: str = "physics") -> None:
        """A simulated bridge in a child process on a free local port, and connect to it. A
        child that does not start raises RobotLinkError("link") with the end of its output."""
        from .builtin_bridge import BuiltinBridge, BuiltinBridgeError

        with self._lock:
            self.disconnect()
            bridge = BuiltinBridge(self.profile, backend)
            try:
                url = bridge.start()
            except BuiltinBridgeError as e:
                bridge.kill()
                self.error = str(e)
                raise RobotLinkError("link", str(e), field="backend") from None
            except BaseException:
                bridge.kill()
                raise
            self.builtin = bridge
            try:
                self._attach(url, bridge.token)
            except BaseException:
                bridge.stop()
                self.builtin = None
                raise

    def connect(self, url: str, token: str) -> None:
        """Connect to a remote bridge (the built-in one is stopped first). A bad URL is refused
        before the present link is touched: a walking robot keeps its operator."""
        problem = bridge_url_problem(url)
        if problem is not None:
            raise RobotLinkError("bad_url", problem, field="url")
        with self._lock:
            self.disconnect()
            self._attach(url, token)

    @staticmethod
    def _client(url: str, token: str) -> BridgeClient:
        return BridgeClient(url, token, name="gaitdeck-dashboard", link=True)

    def _attach(self, url: str, token: str) -> None:
        client = self._client(url, token)
        try:
            client.connect()
        except BridgeError as e:
            self.error = str(e)
            kind = "auth" if e.code == "auth" else "link"
            raise RobotLinkError(kind, f"cannot connect to {url}: {e.message}", field="token" if kind == "auth" else "url") from None
        try:
            self._install(client, url, token)
        except BridgeError as e:
            self.error = f"cannot subscribe to the telemetry of {url}: {e.message}"
            raise RobotLinkError("link", self.error, field="url") from None
        self.on_change()

    def _install(self, client: BridgeClient, url: str, token: str) -> None:
        """Make the connected ``client`` the link (under ``self._lock``); on a BridgeError it is
        closed and nothing changed. Only the current client's messages are taken: a replaced
        link's late ones (another bridge, another clock) would mix into the telemetry."""
        client.add_listener(lambda msg: self._on_message(msg, client))
        try:
            client.subscribe(True)
        except BridgeError:
            client.close()
            raise
        self.samples.clear()
        self.loop = {}
        self.bad_samples, self.bad_sample_reason = 0, None  # counted per link
        boot = (client.last_status or {}).get("boot_id")
        if boot != self._boot_id:  # another bridge, or the same one restarted: it holds none of our pushes
            self.last_verdict, self.last_pushed_params = None, None
        self._boot_id = boot
        self.client, self.url, self._token, self.error = client, url, token, None

    def disconnect(self) -> str:
        """Close the link; a built-in robot stands (a walking one finishes its cycle) and its
        child exits. Returns the child's last line (the robot's last state), or ""."""
        with self._lock:
            self._stop_reconnecting()
            client, self.client, self._token = self.client, None, None
            builtin, self.builtin = self.builtin, None
            last = ""
            if builtin is not None:  # first, while the link still holds the lease: a stand, not a watchdog trip
                last = builtin.stop()
            if client is not None:  # no longer current first: its link-lost notice is ignored
                client.close()
            self.url = None
            self.stop_recording()
            return last

    close = disconnect

    @property
    def connected(self) -> bool:
        return self.client is not None and self.client.connected

    # ------------------------------------------------------------------ reconnect
    def _link_lost(self, lost: BridgeClient, reason: str) -> None:  # the lost client's receiver thread
        with self._lock:
            if lost is not self.client:
                return  # replaced or disconnected meanwhile
            self.error = f"link lost: {reason}"
            self._stop_reconnecting()
            if self.url is None or self._token is None:
                return
            stop = self._reconnect_stop = threading.Event()
            self.reconnecting = True
            threading.Thread(target=self._reconnect, args=(lost, self.url, self._token, stop, self.error),
                             name="gaitdeck-robot-reconnect", daemon=True).start()

    def _stop_reconnecting(self) -> None:  # under self._lock
        if self._reconnect_stop is not None:
            self._reconnect_stop.set()
            self._reconnect_stop = None
        self.reconnecting = False

    def _reconnect(self, lost: BridgeClient, url: str, token: str, stop: threading.Event, lost_error: str) -> None:
        for attempt in itertools.count(1):
            if stop.wait(RECONNECT_DELAYS_S[min(attempt, len(RECONNECT_DELAYS_S)) - 1]):
                return
            fresh, failure = self._client(url, token), None
            try:
                fresh.connect()  # outside the lock: up to its open timeout
            except BridgeError as e:
                failure = e
            with self._lock:
                if stop.is_set() or self.client is not lost:  # someone connected or disconnected meanwhile
                    fresh.close()
                    return
                if failure is None:
                    recording = self._recorder
                    try:
                        self._install(fresh, url, token)
                    except BridgeError as e:
                        failure = e
                    else:
                        lost.close()
                        if recording is not None:  # the samples' clock is the old link's bridge's
                            self.stop_recording()
                        self._stop_reconnecting()
                        self.reconnects += 1
                        self.on_change()
                        return
                if failure.code == "auth":  # the bridge has another token now: retrying cannot help
                    self._stop_reconnecting()
                    self.error = (f"{lost_error}; reconnecting refused: {failure.message} (connect again with "
                                  "the bridge's token)")
                else:
                    self.error = f"{lost_error}; reconnecting (attempt {attempt} failed: {failure.message})"
            self.on_change()
            if failure.code == "auth":
                return

    def _need(self) -> BridgeClient:
        if not self.connected:
            raise RobotLinkError("not_connected", "no robot bridge connected (POST /api/robot/connect)")
        return self.client

    # ------------------------------------------------------------------ commands
    def _operator(self) -> BridgeClient:
        client = self._need()
        try:
            client.acquire_lease(force=False)
        except BridgeError as e:
            if e.code in ("link", "timeout"):  # not a lease held by someone else
                raise self._error(e) from None
            raise RobotLinkError("lease", e.message, field="lease") from None
        return client

    @staticmethod
    def _error(e: BridgeError) -> RobotLinkError:
        kind = {"lease_required": "lease", "lease_held": "lease", "link": "link", "timeout": "link",
                "engine_timeout": "link", "refused": "state"}.get(e.code, "refused")
        reasons = e.reply.get("reasons")  # a list of strings or None (replies.ErrorReply)
        return RobotLinkError(kind, e.message, [str(r) for r in reasons] if reasons else [e.message],
                              field="state" if kind == "state" else e.field or "")

    def _call(self, fn, *args):
        try:
            return fn(*args)
        except BridgeError as e:
            raise self._error(e) from None

    #: how long a start waits for an older bridge's refused / walking event (it answers ok at once) [s]
    OLD_BRIDGE_START_WAIT_S = 1.0

    def _command(self, client: BridgeClient, name: str) -> dict:
        """start / stop / reset; a refusal raises RobotLinkError("state") with the engine's reasons.
        A bridge of 0.5 on answers with what the engine did (``state`` in its answer); an older
        one answers ok before its engine has seen the command and only broadcasts a refused
        event, so for a start the event is awaited a moment (it comes on the next tick)."""
        mark = client.mark()
        reply = self._call(getattr(client, name))
        if "state" in reply or name != "start":
            return reply
        try:
            event = client.wait_for(lambda m: m.get("type") == "event" and (
                m.get("event") == "walking" or (m.get("event") == "refused" and m.get("command") == "start")),
                self.OLD_BRIDGE_START_WAIT_S, since=mark)
        except BridgeError:
            return reply  # no word within the wait: its status will tell
        if event.get("event") == "refused":
            reasons = [str(r) for r in event.get("reasons") or []] or ["refused by the engine"]
            raise RobotLinkError("state", f"start refused: {'; '.join(reasons)}", reasons, field="state")
        return reply

    def push(self, params: GaitParams, version: str | None = None) -> dict:
        """Push a set; returns the bridge's verdict (accepted or refused, reasons, summary,
        changes). A refused set raises RobotLinkError("refused") with the reasons; the robot
        goes on with what it walks. When the link goes before the verdict comes, the verdict
        is ``unknown`` (RobotLinkError("link")): the bridge finishes a push under way, so the
        set may be staged there."""
        client = self._operator()
        version = version or f"v{int(time.time())}-{next(self._versions)}"
        doc = params.model_dump(mode="json")
        try:
            verdict = client.push(doc, version)
        except BridgeError as e:
            if e.code not in ("link", "timeout"):
                raise self._error(e) from None
            why = ("the bridge finishes a push under way when the link goes" if e.code == "link"
                   else "the bridge may still be checking it")
            message = (f"no verdict on {version} ({e.message}): {why}, so {version} may be staged there and walk on "
                       "the next start; the bridge's status says (staged version)"
                       + (" once the link is back" if e.code == "link" else ""))
            unknown = {"type": "unknown", "accepted": None, "version": version, "reasons": [message]}
            self.last_verdict = unknown
            rec = self._recorder
            if rec is not None:
                rec.add_push(version, doc, unknown)
            self.on_change()
            raise RobotLinkError("link", message, [message], field="params", detail=unknown) from None
        self.last_verdict = verdict
        if self._recorder is not None:
            self._recorder.add_push(version, doc, verdict)
        self.on_change()
        if verdict.get("type") != "accepted":
            # the robot's state (or the lease), not the set: a conflict, not a bad set; an older
            # bridge sends no code (refused)
            kind = {"robot_state": "state", "lease": "lease", "engine_timeout": "link"}.get(verdict.get("code"),
                                                                                            "refused")
            raise RobotLinkError(kind, f"the bridge refused {version}", verdict.get("reasons", []),
                                 field="params", detail=verdict)
        self.pushed_versions.append(version)
        self.last_pushed_params = params
        return verdict

    def start(self) -> dict:
        return self._command(self._operator(), "start")

    def stop(self) -> dict:
        return self._command(self._operator(), "stop")

    def estop(self) -> dict:
        return self._call(self._need().estop)  # any client may e-stop

    def reset(self) -> dict:
        return self._command(self._operator(), "reset")

    def disturb(self, impulse_n_s) -> dict:
        return self._call(self._operator().disturb, impulse_n_s)

    # ------------------------------------------------------------------ state
    def status(self) -> dict:
        client = self.client
        bridge = client.last_status if client is not None else {}
        if bridge:
            bridge = live_bridge_status(bridge, self.samples[-1] if self.samples else None)
        return {
            "connected": self.connected, "url": self.url, "builtin": self.builtin is not None,
            "backend": (bridge.get("backend") or {}).get("name") if bridge else None,
            "error": self.error, "rtt_ms": None if client is None or client.rtt_s is None else client.rtt_s * 1e3,
            "bridge": bridge, "loop": self.loop, "last_verdict": self.last_verdict,
            "recording": None if self._recorder is None else {"path": str(self._recorder.path),
                                                             "messages": self._recorder.messages},
            "last_recording": None if self.last_recording is None else str(self.last_recording),
            "events": list(self.events)[-20:], "reconnecting": self.reconnecting, "reconnects": self.reconnects,
            "bad_samples": self.bad_samples, "bad_sample_reason": self.bad_sample_reason,
            "link": client.link_stats if client is not None else {},
            "builtin_pid": self.builtin.pid if self.builtin is not None else None,
        }

    def add_listener(self, fn: Callable[[dict], None]) -> None:
        self._listeners.append(fn)

    def _on_message(self, msg: dict, source: BridgeClient) -> None:  # receiver thread of ``source``
        if source is not self.client:
            return  # a replaced or closed link's late message
        kind = msg.get("type")
        if kind == "telemetry":
            good = []  # the batch read with its model (BridgeClient); each sample is checked here
            for s in msg["samples"]:
                problem = sample_problem(s)
                if problem is None:
                    good.append(s)
                else:
                    self.bad_samples += 1
                    if self.bad_samples == 1 or self.bad_samples % 1000 == 0:
                        log.warning("dropped %d malformed telemetry sample(s) from %s; latest: %s",
                                    self.bad_samples, self.url, problem)
                    self.bad_sample_reason = problem
            self.samples.extend(good)
            self.loop = msg.get("loop") or {}
            rec = self._recorder
            if rec is not None:
                for s in good:
                    rec.add_sample(s)
        elif kind == "event":
            self.events.append(msg)
            if self._recorder is not None:
                self._recorder.add_event(msg)
        elif kind == "link":
            self._link_lost(source, str(msg.get("reason", "")))
        for fn in list(self._listeners):
            try:
                fn(msg)
            except Exception:  # noqa: BLE001 - a view must not break the link
                pass
        if kind in ("event", "status", "link"):
            self.on_change()

    def telemetry(self, seconds: float = 10.0) -> list[dict]:
        samples = list(self.samples)
        if not samples:
            return []
        t_end = samples[-1]["t"]
        return [s for s in samples if s["t"] >= t_end - seconds]

    def measured_energy(self, window_s: float = ENERGY_WINDOW_S) -> dict | None:
        """Measured currents over the last window in the Table 7.1 layout (one leg, the
        mean of both): mean |current| [A], electrical power at the supply voltage [W] and
        energy over ``ENERGY_WINDOW_S`` [J]."""
        samples = self.telemetry(window_s)
        cur = np.array([s["current_a"] for s in samples if s.get("current_a") is not None], dtype=float)
        if cur.ndim != 3 or cur.shape[0] < 2:
            return None
        with np.errstate(invalid="ignore"):
            mean_a = np.nanmean(np.abs(cur), axis=(0, 1))  # (6,) both legs averaged
        if not np.isfinite(mean_a).any():
            return None
        v = self.profile.supply_voltage_v
        rows = [{"joint": j, "current_a": float(a), "power_w": float(a * v), "energy_j": float(a * v * ENERGY_WINDOW_S)}
                for j, a in zip(JOINTS, mean_a)]
        return {"window_s": float(samples[-1]["t"] - samples[0]["t"]), "supply_voltage_v": v, "rows": rows,
                "total_current_a": float(np.nansum(mean_a)), "total_power_w": float(np.nansum(mean_a) * v),
                "total_energy_j": float(np.nansum(mean_a) * v * ENERGY_WINDOW_S)}

    # ------------------------------------------------------------------ recording
    def start_recording(self) -> Path:
        from ..hardware.recording import TelemetryRecorder

        with self._lock:
            if self._recorder is not None:
                return self._recorder.path
            name = time.strftime("robot-%Y%m%d-%H%M%S.mcap")
            self._recorder = TelemetryRecorder(self.data_dir / "recordings" / name,
                                               {"profile": self.profile.name, "bridge": self.url or ""})
            self.on_change()
            return self._recorder.path

    def stop_recording(self) -> Path | None:
        with self._lock:
            rec, self._recorder = self._recorder, None
            if rec is None:
                return None
            self.last_recording = rec.finish()
            self.on_change()
            return self.last_recording

    @property
    def recording(self) -> bool:
        return self._recorder is not None
