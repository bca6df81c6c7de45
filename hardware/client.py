"""The bridge client the dashboard and ``gaitdeck push`` use (blocking API, background threads).

``BridgeClient(url, token).connect()`` says hello (version check) and authenticates; then a
receiver thread dispatches answers to the waiting call (matched by id), and events, status
and telemetry to listeners; a heartbeat thread sends one every 100 ms so the bridge's
watchdog (0.5 s) stays quiet only while this process is alive and connected.

With ``link=True`` (the dashboard) the WebSocket lives in a link process of its own
(:mod:`.link`) that sends the operator's heartbeats on its own clock, so they never wait for
this interpreter's GIL; this process's heartbeats then only tell the link it is alive, and
``rtt_s`` / ``link_stats`` are the link's round trip to the bridge.

The client keeps the last ``HISTORY`` unsolicited messages other than telemetry (events,
status, the link-lost notice), numbered in order of arrival, so an event that comes before
the caller starts waiting is not missed::

    mark = client.mark()
    client.start()
    client.wait_for(lambda m: m.get("event") == "applied", 10, since=mark)
"""

from __future__ import annotations

import itertools
import json
import logging
import threading
import time
from collections import deque
from typing import Any, Callable

from websockets.exceptions import ConnectionClosed, InvalidURI, WebSocketException
from websockets.sync.client import connect

from ..kinematics.errors import GaitdeckError
from ..kinematics.documents import quote
from . import protocol as P
from .replies import ReplyError
from .replies import read as read_reply

log = logging.getLogger("gaitdeck.bridge.client")

#: unsolicited messages (telemetry excepted) kept for ``wait_for(..., since=mark)``: each event
#: comes with a status, so this is the last 128 events; a mark that old is an error, not a miss
HISTORY = 256
ALIVE_ID = "alive-"  # ids of the heartbeats to a link process (this client's calls use integers)
_JSON_KINDS = {list: "array", str: "string", int: "number", float: "number", bool: "boolean", type(None): "null"}


def bridge_url_problem(url) -> str | None:
    """Why ``url`` is not a bridge address (``ws://HOST:PORT`` or ``wss://...``), or None. Checked
    before anything is torn down: ``ws://127.0.0.1:99999`` or ``ws://[::1`` raised ValueError
    deep in the websocket library, after the old link was closed."""
    from urllib.parse import urlsplit

    if not isinstance(url, str) or len(url) > 300:
        return f"{quote(url, 60)} is not a ws:// or wss:// URL of at most 300 characters"
    try:
        parts = urlsplit(url)
        port = parts.port  # ValueError when out of range or not a number
    except ValueError as e:
        return f"{quote(url, 80)} is not a valid URL: {e}"
    if parts.scheme not in ("ws", "wss"):
        return f"{quote(url, 80)} is not a ws:// or wss:// URL"
    if not parts.hostname or len(parts.hostname) > 253:
        return f"{quote(url, 80)} has no host name, or one longer than 253 characters"
    if port == 0:
        return f"{quote(url, 80)}: port 0 is not a port a bridge listens on"
    return None


class _BadFrame(GaitdeckError):
    """A frame no bridge sends: the link is closed (what else it says cannot be trusted)."""


class BridgeError(GaitdeckError):
    """A refused or failed bridge call: ``code`` (protocol error code or "link") and message."""

    def __init__(self, code: str, message: str, field: str | None = None, reply: dict | None = None):
        super().__init__(f"{code}: {message}")
        self.code, self.message, self.field, self.reply = code, message, field, reply or {}


class BridgeClient:
    def __init__(self, url: str, token: str, name: str = "gaitdeck", timeout_s: float = 5.0,
                 heartbeat_period_s: float = P.HEARTBEAT_PERIOD_S, link: bool = False):
        self.url, self.token, self.name, self.timeout_s = url, token, name, timeout_s
        self.heartbeat_period_s = heartbeat_period_s
        self.link = link
        self.link_stats: dict = {}  # with link=True: the link process's heartbeat statistics
        self._ws = None
        self._ids = itertools.count(1)
        self._pending: dict[Any, tuple[threading.Event, list]] = {}
        self._lock = threading.Lock()
        self._listeners: list[Callable[[dict], None]] = []
        # guards _listeners, _history and _arrived together, so that a wait_for sees every message
        # exactly once: either in its snapshot of the history or through its listener
        self._rx_lock = threading.Lock()
        self._history: deque[tuple[int, dict]] = deque(maxlen=HISTORY)
        self._arrived = 0  # arrival number of the last message put in the history
        self._closed = threading.Event()
        self.hello: dict = {}
        self.last_status: dict = {}
        self.rtt_s: float | None = None
        self.connected = False
        self.close_reason = ""
        self.bad_messages = 0  # messages from the bridge off their model (see _off_model)

    # ------------------------------------------------------------------ life cycle
    def connect(self) -> "BridgeClient":
        try:
            if self.link:
                from .link import LinkTransport

                self._ws = LinkTransport.open(self.url, self.timeout_s, self.heartbeat_period_s, P.PROTOCOL_VERSION,
                                              P.OVERTAKE)
            else:
                self._ws = connect(self.url, open_timeout=self.timeout_s, max_size=None, close_timeout=1.0)
        except (OSError, InvalidURI, WebSocketException, TimeoutError) as e:
            raise BridgeError("link", f"cannot connect to {self.url}: {e}") from None
        self.connected = True
        threading.Thread(target=self._receive, name="gaitdeck-bridge-rx", daemon=True).start()
        try:
            self.hello = self.call("hello", protocol=P.PROTOCOL_VERSION, client=self.name)
            reply = self.call("auth", token=self.token)
        except BridgeError:
            self.close()
            raise
        self.last_status = reply.get("status", {})
        threading.Thread(target=self._heartbeat, name="gaitdeck-bridge-hb", daemon=True).start()
        return self

    def close(self) -> None:
        self._closed.set()
        self.connected = False
        if self._ws is not None:
            try:
                self._ws.close()
            except Exception:  # noqa: BLE001 - closing a dead link
                pass

    def __enter__(self):
        return self.connect() if not self.connected else self

    def __exit__(self, *exc):
        self.close()

    def add_listener(self, fn: Callable[[dict], None]) -> None:
        """``fn(message)`` for every event, status and telemetry message (receiver thread)."""
        with self._rx_lock:
            self._listeners.append(fn)

    def mark(self) -> int:
        """The arrival number of the latest unsolicited message: pass it to ``wait_for(...,
        since=mark)`` to also see what comes between now and that call."""
        with self._rx_lock:
            return self._arrived

    # ------------------------------------------------------------------ calls
    def call(self, type_: str, timeout_s: float | None = None, **fields) -> dict:
        """Send one message and wait for its answer; an ``error`` answer raises BridgeError."""
        if not self.connected:
            raise BridgeError("link", f"not connected to {self.url} ({self.close_reason or 'closed'})")
        mid = next(self._ids)
        done, box = threading.Event(), []
        with self._lock:  # again under the receiver's lock: a slot put after it failed them waited out its timeout
            if not self.connected:
                raise BridgeError("link", f"not connected to {self.url} ({self.close_reason or 'closed'})")
            self._pending[mid] = (done, box)
        try:
            self._ws.send(json.dumps({"v": P.PROTOCOL_VERSION, "type": type_, "id": mid, **fields}))
        except (ConnectionClosed, OSError) as e:
            with self._lock:
                self._pending.pop(mid, None)
            raise BridgeError("link", f"link to {self.url} lost: {e}") from None
        if not done.wait(self.timeout_s if timeout_s is None else timeout_s):
            with self._lock:
                self._pending.pop(mid, None)
            raise BridgeError("timeout", f"no answer to {type_} within "
                                         f"{self.timeout_s if timeout_s is None else timeout_s:g} s")
        reply = box[0]
        if reply.get("type") == "error":
            raise BridgeError(reply.get("code", "error"), reply.get("message", ""), reply.get("field"), reply)
        return reply

    def acquire_lease(self, force: bool = False) -> dict:
        return self.call("lease", action="acquire", force=force)

    def release_lease(self) -> dict:
        return self.call("lease", action="release")

    def push(self, params: dict, version: str) -> dict:
        """The verdict: ``type`` accepted or refused, with reasons, summary and changes."""
        return self.call("push", timeout_s=max(self.timeout_s, 30.0), version=version, params=params)

    def start(self) -> dict:
        return self.call("start")

    def stop(self) -> dict:
        return self.call("stop")

    def estop(self) -> dict:
        return self.call("estop")

    def reset(self) -> dict:
        return self.call("reset")

    def disturb(self, impulse_n_s) -> dict:
        return self.call("disturb", impulse_n_s=[float(x) for x in impulse_n_s])

    def status(self) -> dict:
        self.last_status = self.call("status")["status"]
        return self.last_status

    def subscribe(self, telemetry: bool = True) -> dict:
        return self.call("subscribe", telemetry=telemetry)

    def wait_for(self, predicate: Callable[[dict], bool], timeout_s: float, since: int | None = None) -> dict:
        """The first message from the bridge that satisfies ``predicate``.

        Without ``since`` only messages arriving after this call count (an older event is never
        taken for a new one). With ``since=mark()`` taken before the action, the events and
        status that arrived in between count too (telemetry is not kept: a telemetry predicate
        sees the batches from this call on). Raises BridgeError ``timeout``; ``link`` when the
        link is or goes down first; ``history`` when more than ``HISTORY`` messages arrived
        since the mark and none of those kept matches (the awaited one may have been dropped).
        """
        hit: list[dict] = []
        failed: list[BaseException] = []
        ev = threading.Event()

        def listener(msg):
            if ev.is_set():
                return
            try:
                if predicate(msg):
                    hit.append(msg)
                    ev.set()
                elif msg.get("type") == "link":
                    ev.set()
            except Exception as e:  # noqa: BLE001 - raised in the caller, not lost in the receiver
                failed.append(e)
                ev.set()

        with self._rx_lock:
            backlog = [] if since is None else [m for n, m in self._history if n > since]
            dropped = since is not None and self._arrived - since > len(backlog)
            self._listeners.append(listener)
        try:
            for msg in backlog:
                if predicate(msg):
                    return msg
            if dropped:
                raise BridgeError("history", f"more than {HISTORY} messages arrived since mark {since}; "
                                             "the awaited one may have been dropped")
            if not self.connected:
                raise BridgeError("link", f"not connected to {self.url} ({self.close_reason or 'closed'})")
            if not ev.wait(timeout_s):
                raise BridgeError("timeout", f"the awaited bridge message did not come within {timeout_s:g} s")
            if failed:
                raise failed[0]
            if not hit:
                raise BridgeError("link", f"link to {self.url} lost while waiting ({self.close_reason or 'closed'})")
            return hit[0]
        finally:
            with self._rx_lock:
                self._listeners.remove(listener)

    # ------------------------------------------------------------------ threads
    def _receive(self) -> None:
        bad = False
        try:
            for raw in self._ws:
                msg = self._decode(raw)
                re = msg.get("re")
                try:
                    read_reply(msg)
                except ReplyError as e:  # an answer says so to its caller; anything else is dropped
                    msg = self._off_model(msg, e)
                    if msg is None:
                        continue
                if isinstance(re, str) and re.startswith(ALIVE_ID) and self.link:
                    self._link_answer(msg)
                    continue
                if isinstance(re, (str, int)) and not isinstance(re, bool):  # ids are ours: str or int
                    with self._lock:
                        waiter = self._pending.pop(re, None)
                    if waiter is not None:
                        waiter[1].append(msg)
                        waiter[0].set()
                        continue
                if msg.get("type") == "status":  # its status an object: replies.read
                    self.last_status = msg["status"]
                self._deliver(msg)
        except (ConnectionClosed, OSError) as e:
            self.close_reason = str(e)
        except _BadFrame as e:
            bad, self.close_reason = True, str(e)
            log.error("closing the link to %s: %s", self.url, e)
        except Exception as e:  # noqa: BLE001 - a bug here must not leave a half-dead link
            bad, self.close_reason = True, f"the client failed on a message from the bridge: {type(e).__name__}: {e}"
            log.exception("closing the link to %s: failed on a message from it", self.url)
        finally:
            # what waits fails now, before the close (which may wait for the bridge's answer)
            with self._lock:
                self.connected = False
                pending, self._pending = self._pending, {}
            for done, box in pending.values():
                box.append({"type": "error", "code": "link", "message": f"link lost: {self.close_reason}"})
                done.set()
            self._deliver({"type": "link", "connected": False, "reason": self.close_reason})
            if bad:
                self._closed.set()  # the heartbeat thread ends
                try:
                    self._ws.close(1002, "not a JSON object" if "JSON object" in self.close_reason else "client error")
                except Exception:  # noqa: BLE001 - closing a link already going
                    pass

    @staticmethod
    def _decode(raw) -> dict:
        try:
            msg = json.loads(raw)
        except (ValueError, RecursionError) as e:  # UnicodeDecodeError is a ValueError
            why = f"not JSON ({e})"
        else:
            if isinstance(msg, dict):
                return msg
            why = f"a JSON {_JSON_KINDS.get(type(msg), type(msg).__name__)}"
        preview = raw[:120]
        more = f" ({len(raw)} {'bytes' if isinstance(raw, bytes) else 'characters'})" if len(raw) > 120 else ""
        raise _BadFrame(f"the bridge sent a frame that is not a JSON object: {why}: {preview!r}{more}")

    def _off_model(self, msg: dict, e: ReplyError) -> dict | None:
        """A message off its model (:mod:`.replies`): an answer becomes an ``error`` for the
        call waiting on it (``bad_reply``, naming the field); anything else is dropped, counted
        and logged (the first, then every 100th)."""
        self.bad_messages += 1
        if self.bad_messages == 1 or self.bad_messages % 100 == 0:
            log.warning("%d message(s) from %s off the protocol; latest: %s %s", self.bad_messages, self.url,
                        quote(msg.get("type"), 20), e)
        if msg.get("re") is None:
            return None
        return {"v": P.PROTOCOL_VERSION, "type": "error", "re": msg.get("re"), "code": "bad_reply",
                "message": f"the bridge's answer is off the protocol: {e}", "field": e.field}

    def _deliver(self, msg: dict) -> None:
        """To the history (numbered) and the listeners; one lock, so a waiter registering at the
        same moment sees the message in exactly one of the two."""
        with self._rx_lock:
            if msg.get("type") != "telemetry":  # 25 a second would push the events out
                self._arrived += 1
                self._history.append((self._arrived, msg))
            listeners = list(self._listeners)
        for fn in listeners:
            try:
                fn(msg)
            except Exception:  # noqa: BLE001 - a listener must not kill the link
                pass

    def _heartbeat(self) -> None:
        if self.link:
            return self._alive()
        while not self._closed.wait(self.heartbeat_period_s):
            if not self.connected:
                return
            t0 = time.perf_counter()
            try:
                self.call("heartbeat", timeout_s=2.0)
                self.rtt_s = time.perf_counter() - t0
            except BridgeError:
                if not self.connected:
                    return

    def _alive(self) -> None:
        """With a link process: tell it this process is alive, every period, without waiting for
        its answer (the receiver takes it: ``_link_answer``), so the signal needs this
        interpreter only for a moment each time."""
        for n in itertools.count(1):
            if self._closed.wait(self.heartbeat_period_s) or not self.connected:
                return
            try:
                self._ws.send(json.dumps({"v": P.PROTOCOL_VERSION, "type": "heartbeat", "id": f"{ALIVE_ID}{n}"}))
            except (ConnectionClosed, OSError):
                return

    def _link_answer(self, msg: dict) -> None:
        stats = msg.get("link")
        if isinstance(stats, dict):  # the link process's round trip to the bridge, and its other numbers
            self.link_stats = stats
            rtt_ms = stats.get("rtt_ms")
            self.rtt_s = rtt_ms / 1e3 if isinstance(rtt_ms, (int, float)) else None
