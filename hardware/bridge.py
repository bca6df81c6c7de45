"""The robot bridge: the engine loop over a backend, served over the WebSocket protocol.

Over 500 lines: one server whose connections, dispatch, lease and broadcasts share its clients;
the parts that stand alone are modules (listener, admission, protocol, replies, safety).

Processes and threads: given a backend factory (what ``gaitdeck bridge`` does), the engine
runs its real-time loop in a process of its own (:mod:`engine_process`), where nothing on the
network can take its CPU or its GIL; given a backend instance (tests that step the engine by
hand), in a thread of this process. The WebSocket server runs an asyncio loop in a thread,
accepting connections at a bounded rate (:mod:`listener`); validation of pushes (two analyses
and the transition check, ~15 ms) runs on a worker thread so neither the network loop nor the
other clients wait for it. The engine's events are broadcast to every authenticated client, its
telemetry in batches at ``TELEMETRY_HZ`` to subscribers.

Who may do what (see :mod:`protocol`): hello, then auth with the token (within
``AUTH_TIMEOUT_S`` of connecting, or the connection is closed); e-stop, status,
heartbeat and subscribe for every authenticated client; push, start, stop, reset and disturb
only for the holder of the operator lease. Only the operator's heartbeats feed the watchdog:
if they stop for 0.5 s (the dashboard was killed, the link dropped) the robot finishes its
step and stands.
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import math
import secrets
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
from websockets.asyncio.server import Server, ServerConnection
from websockets.exceptions import ConnectionClosed
from websockets.server import ServerProtocol

from ..gait.params import GaitParams
from ..kinematics.profile import RobotProfile
from . import protocol as P
from . import replies as R
from .admission import CLOSE_TRY_LATER, PREAUTH_MAX_BYTES, Admission, PeerFailures, RateLimit, set_frame_limit
from .auth import token_matches
from .backends.base import Backend
from .engine import Engine, EngineConfig, StagedSet
from .engine_process import EngineProcess
from .listener import BoundedListener, CuttingConnection, SummarisedHandshakeFailures, listening_sockets
from .push_gate import describe_policy
from .safety import SafetyConfig, validate_push

log = logging.getLogger("gaitdeck.bridge")
BRIDGE_VERSION = "0.6"
MAX_AUTH_FAILURES = 3
#: a connection that has not authenticated this long after it opened is closed (1008): anything on
#: the robot's network could otherwise hold connections open for ever. Authenticated clients stay
#: (a dead peer is dropped by the websocket pings, 5 s + 5 s).
AUTH_TIMEOUT_S = 10.0
STAGE_TIMEOUT_S = 2.0  # the engine takes a command on its next tick (10 ms at 100 Hz)
#: a client whose socket holds more than this unsent is skipped for telemetry (it cannot keep up)
SLOW_CLIENT_BYTES = 1 << 20
#: refusals a second answered HTTP 503; beyond, a connection over the caps is reset at accept
POLITE_REFUSALS_PER_S = 20
#: the kernel's queue of connections not yet accepted: beyond it a flood's SYNs wait in the
#: kernel (and are retried by the sender after a second), costing this process nothing
LISTEN_BACKLOG = 64
#: connections accepted a second at most (bursts of LISTEN_BACKLOG): what a connection flood
#: can cost the network loop, whatever its rate (see listener)
ACCEPTS_PER_S = 200
PING_INTERVAL_S = PING_TIMEOUT_S = 5.0
READER_CLOCK_S = 0.02  # how often the server loop tells the engine it runs (the watchdog's reader check)
OVERTAKE = P.OVERTAKE  # what does not wait for a push under validation (see protocol)
#: the lateness values the loop statistics of a telemetry batch are taken over
STATS_TICKS = 1000


def _host_of(address) -> str:
    """The host of a socket address (a tuple), or the address itself as text."""
    return str(address[0]) if isinstance(address, tuple) else str(address)


def next_slot(last: float, now: float, period: float) -> float:
    """The deadline after ``last`` on the grid ``last + k * period``: the next one, or, when the
    loop was held past it, the latest slot already due (sent at once); the missed ones in
    between are skipped, not sent in a burst (each would only repeat what that batch holds)."""
    nxt = last + period
    if now >= nxt + period:
        nxt += (now - nxt) // period * period
    return nxt


@dataclass(eq=False)
class Client:
    ws: CuttingConnection
    number: int
    name: str = ""
    hello: bool = False
    authed: bool = False
    auth_failures: int = 0
    telemetry: bool = False
    last_seen: float = field(default_factory=time.monotonic)
    #: the close of a connection that did not authenticate in time (kept: a bare task may be collected)
    auth_close: asyncio.Task | None = None
    peer: str = ""  # the remote address, for the per-address count of wrong tokens
    rate: RateLimit = field(default_factory=RateLimit)
    drop_window_start: float = 0.0
    drops_in_window: int = 0

    @property
    def label(self) -> str:
        return f"{self.name or 'client'}#{self.number}"


class Bridge:
    """The bridge over one backend. ``start()`` returns once it listens; ``stop()`` stands the
    robot (if walking) before closing."""

    def __init__(self, backend: Backend | Callable[[], Backend], profile: RobotProfile, token: str,
                 initial: GaitParams,
                 host: str = "127.0.0.1", port: int = 8765, engine_config: EngineConfig | None = None,
                 safety: SafetyConfig | None = None):
        self.profile = profile
        self.token = token
        self.host, self.port = host, port
        # the transition check validates the ramps this engine will really play
        self.engine_config = engine_config or EngineConfig()
        self.safety = safety or SafetyConfig()
        self._physics_robot = None  # the physics gate's robot, built on the first push (validator thread)
        # the initial set is only held standing: its walk is judged when it is pushed or started
        verdict = validate_push(initial, "initial", profile, None, replace(self.safety, gate="analytic"),
                                engine=self.engine_config)
        if verdict.staged is None:
            stand = StagedSet.of(initial, "initial")  # still the stand pose; walking it will be refused
        else:
            stand = verdict.staged
        self._initial = stand
        if isinstance(backend, Backend):  # one that lives here: the engine in a thread
            self.engine = Engine(backend, profile, stand, self.engine_config, on_event=self._on_engine_event)
        else:  # a factory: the backend is built, and the engine runs, in a process of their own
            self.engine = EngineProcess(backend, profile, stand, self.engine_config, on_event=self._on_engine_event)
        self.clients: set[Client] = set()
        self.operator: Client | None = None
        self.walk_params: GaitParams | None = initial  # what the robot holds: the base of "what changes"
        self._numbers = itertools.count(1)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._stop_async: asyncio.Event | None = None
        self._error: BaseException | None = None
        self._validator = ThreadPoolExecutor(1, thread_name_prefix="gaitdeck-validate")
        self.push_log: list[dict] = []
        self.boot_id = secrets.token_hex(8)  # new at every start: a client can tell a restarted bridge
        self.admission = Admission()
        self.peer_failures = PeerFailures()
        self.refused_connections = 0
        self.reset_connections = 0  # of those, reset at accept (a flood beyond the polite answers)
        self.listener: BoundedListener | None = None  # accepts at ACCEPTS_PER_S at most
        self.handshake_failures = SummarisedHandshakeFailures()
        self._refusal_logged = 0.0
        self._polite_window_start, self._polite_in_window = 0.0, 0

    # ------------------------------------------------------------------ life cycle
    def start(self, timeout_s: float = 30.0) -> int:
        """Open the backend, start the engine loop and the server; returns the port."""
        self.engine.start_loop()
        self._thread = threading.Thread(target=self._serve_thread, name="gaitdeck-bridge-ws", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            raise RuntimeError("the bridge server did not start")
        if self._error is not None:
            self.engine.stop_loop()
            raise self._error
        return self.port

    def stop(self, stand_timeout_s: float = 5.0) -> None:
        """Stand the robot if it walks (never drop it), then close the server and the backend."""
        if self.engine.state == "walking":
            self.engine.submit("stop")
            t_end = time.monotonic() + stand_timeout_s
            while self.engine.state == "walking" and time.monotonic() < t_end:
                time.sleep(0.02)
        if self._loop is not None and self._stop_async is not None:
            try:
                self._loop.call_soon_threadsafe(self._stop_async.set)
            except RuntimeError:
                pass  # the server loop is closed already: a second stop()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.engine.stop_loop()
        self._validator.shutdown(wait=False)

    def _serve_thread(self) -> None:
        try:
            asyncio.run(self._serve())
        except BaseException as e:  # noqa: BLE001 - reported to start()
            self._error = e
            self._ready.set()

    async def _serve(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._stop_async = asyncio.Event()
        try:
            sockets = listening_sockets(self.host, self.port, LISTEN_BACKLOG)
        except OSError as e:
            raise OSError(e.errno, f"cannot listen on {self.host}:{self.port}: {e.strerror}") from None
        ws_log = logging.getLogger(f"gaitdeck.bridge.websockets.{id(self):x}")  # one filter per bridge
        ws_log.addFilter(self.handshake_failures)
        server = Server(self._handle, process_request=self._admit, logger=ws_log)
        listener = BoundedListener(sockets, self._connection_factory(server), self.turned_away_at_accept,
                                   rate_hz=ACCEPTS_PER_S, burst=LISTEN_BACKLOG)
        self.listener = listener
        server.wrap(listener)
        listener.start()
        try:
            self.port = sockets[0].getsockname()[1] if self.port == 0 else self.port
            self._ready.set()
            telemetry = asyncio.create_task(self._telemetry_pump())
            reader = asyncio.create_task(self._reader_clock())
            await self._stop_async.wait()
            telemetry.cancel()
            reader.cancel()
        finally:
            server.close()
            await server.wait_closed()

    @staticmethod
    def _connection_factory(server: Server) -> Callable[[], ServerConnection]:
        """The protocol of one accepted connection, as websockets' ``serve`` makes it, but without
        permessage-deflate: with it, an unauthenticated client's 1 MB frames that compress to
        1 kB were neither refused by the pre-authentication frame limit nor answered, and the
        bridge read them (2-3 GB) until the authentication deadline closed the connection 10 s
        later; it would also spend the network loop's CPU compressing every subscriber's
        telemetry. Until the client authenticates, a frame may be PREAUTH_MAX_BYTES at most,
        from its very first one (a limit set once the handler runs came after the first frame
        was read)."""

        def factory() -> ServerConnection:
            protocol = ServerProtocol(max_size=PREAUTH_MAX_BYTES, logger=server.logger)
            return CuttingConnection(protocol, server, ping_interval=PING_INTERVAL_S, ping_timeout=PING_TIMEOUT_S)

        return factory

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    # ------------------------------------------------------------------ connections
    async def _handle(self, ws: CuttingConnection) -> None:
        """One connection's messages, answered in order, except that the few in ``OVERTAKE`` do
        not wait for a push of the same client under validation (at most one is)."""
        why = self._refusal(ws.remote_address)
        if why is not None:  # admitted by the handshake, but others came meanwhile
            await ws.close(CLOSE_TRY_LATER, why[:120])
            return
        client = Client(ws, next(self._numbers), peer=_host_of(ws.remote_address))
        self.clients.add(client)
        pushing: asyncio.Task | None = None
        # a handle, not a task awaiting the close: cancelling it when the handler ends is a no-op
        # once it fired, and never cuts a close under way
        auth_deadline = asyncio.get_running_loop().call_later(AUTH_TIMEOUT_S, self._auth_timeout, client,
                                                              AUTH_TIMEOUT_S)
        try:
            async for raw in ws:
                client.last_seen = time.monotonic()
                over = client is not self.operator and not client.rate.allow()
                if over and "estop" not in (raw if isinstance(raw, str) else raw.decode("utf-8", "replace")):
                    if await self._dropped(client):  # unparsed: a flood costs the read, no more
                        break
                    continue
                msg = await self._parse(client, raw)
                if msg is None:
                    continue
                if over and msg.type != "estop":
                    if await self._dropped(client):
                        break
                    continue
                if pushing is not None and msg.type not in OVERTAKE:
                    await pushing  # a start right after a push starts the pushed set
                    pushing = None
                if msg.type == "push":
                    pushing = asyncio.create_task(self._answer(client, msg))
                    continue
                was_authed = client.authed
                await self._answer(client, msg)
                if client.authed and not was_authed:
                    set_frame_limit(ws, P.HARD_LIMIT_BYTES)
                    ws.trusted()
                if client.auth_failures >= MAX_AUTH_FAILURES:
                    await ws.close(1008, "too many failed authentications")
                    break
        except ConnectionClosed:
            pass
        finally:
            auth_deadline.cancel()
            if pushing is not None:  # a push under way when the link goes is finished, as before
                await asyncio.wait([pushing])
            self.clients.discard(client)
            if self.operator is client:
                self.operator = None  # the watchdog stands the robot if it was walking
                self._broadcast_status()

    def _why_refused(self, peer_address) -> str | None:
        peer = _host_of(peer_address)
        waiting = [c for c in self.clients if not c.authed]
        return self.admission.refusal(len(self.clients), len(waiting), sum(1 for c in waiting if c.peer == peer))

    def _refusal(self, peer_address) -> str | None:
        """Why a new connection from ``peer_address`` (a socket address) is refused, counted
        and logged (once per 10 s), or None to take it."""
        why = self._why_refused(peer_address)
        if why is not None:
            self.refused_connections += 1
            if time.monotonic() - self._refusal_logged > 10.0:
                self._refusal_logged = time.monotonic()
                log.warning("refusing connections: %s (%d refused so far, %d of them reset at accept)", why,
                            self.refused_connections, self.reset_connections)
        return why

    def turned_away_at_accept(self, peer_address) -> bool:
        """Whether a new TCP connection over the caps is reset at once, unread (True), rather
        than answered HTTP 503 once its request is read: the first ``POLITE_REFUSALS_PER_S``
        refusals of each second get the 503 (an honest client learns why); the rest of a flood
        costs the accept and no more."""
        if self._why_refused(peer_address) is None:
            return False
        now = time.monotonic()
        if now - self._polite_window_start >= 1.0:
            self._polite_window_start, self._polite_in_window = now, 0
        self._polite_in_window += 1
        if self._polite_in_window <= POLITE_REFUSALS_PER_S:
            return False  # _admit answers it, after the request is read
        self.reset_connections += 1
        self._refusal(peer_address)
        return True

    def _admit(self, connection, request):
        """Before the websocket handshake: a connection over the caps gets a plain HTTP 503 and
        costs neither a handshake nor a handler."""
        why = self._refusal(connection.remote_address)
        return None if why is None else connection.respond(503, f"try again later: {why}\n")

    async def _dropped(self, client: Client) -> bool:
        """A request over the client's rate is dropped unanswered; once a second the client is
        told (``rate_limited``, no ``re``: the requests were not read). A client that keeps
        sending ten times the rate is closed (1008). Returns whether it was closed."""
        now = time.monotonic()
        if now - client.drop_window_start >= 1.0:
            client.drop_window_start, client.drops_in_window = now, 0
        client.drops_in_window += 1
        if client.drops_in_window > 10 * client.rate.rate_hz:
            log.warning("closing %s from %s: a request flood (over %g a second)", client.label, client.peer,
                        10 * client.rate.rate_hz)
            await client.ws.close(1008, "request flood: more than ten times the allowed rate")
            return True
        if client.drops_in_window == 1:
            await self._send(client, P.error("rate_limited", f"more than {client.rate.rate_hz:g} requests a second "
                                                             f"(bursts of {client.rate.burst:g}): requests are dropped "
                                                             "unanswered; slow down", None, None))
        return False

    def _auth_timeout(self, client: Client, after_s: float) -> None:
        if client.authed or client not in self.clients:
            return
        log.warning("closing %s from %s: not authenticated within %g s", client.label, client.ws.remote_address,
                    after_s)
        client.auth_close = asyncio.ensure_future(client.ws.close(1008, f"not authenticated within {after_s:g} s "
                                                                        "of connecting"))

    async def _parse(self, client: Client, raw):
        """The message, or None when it was refused (and answered)."""
        try:
            return P.parse(raw)
        except P.ProtocolError as e:
            text = P.dumps(e.to_message())
        except Exception as e:  # noqa: BLE001 - as in _answer
            text = self._internal(client, "a message", e, None)
        await self._send_text(client, text)
        return None

    async def _answer(self, client: Client, msg) -> None:
        """Dispatch and answer one message. A bug met on the way is answered ``internal`` and
        logged with its traceback: it must not close the link (the operator's: the watchdog
        would stand the robot). Nothing is rolled back: what the handling did before the
        failure stays (a status or a refused check did nothing)."""
        try:
            reply = await self._dispatch(client, msg)
            text = None if reply is None else P.dumps(reply)
        except P.ProtocolError as e:
            text = P.dumps(e.to_message())
        except ConnectionClosed:
            raise
        except Exception as e:  # noqa: BLE001 - see above
            text = self._internal(client, msg.type, e, msg.id)
        if text is not None:
            await self._send_text(client, text)

    @staticmethod
    def _internal(client: Client, what: str, e: Exception, re) -> str:
        log.exception("internal error handling %s from %s", what, client.label)
        detail = f"{type(e).__name__}: {e}"[:300]
        return P.dumps(P.error("internal", f"internal error handling {what}: {detail} (logged on the bridge)", None, re))

    async def _send(self, client: Client, msg: dict) -> None:
        await self._send_text(client, P.dumps(msg))

    async def _dispatch(self, client: Client, msg) -> dict | None:
        t = msg.type
        re = msg.id
        if t == "hello":
            if msg.protocol != P.PROTOCOL_VERSION:
                raise P.ProtocolError("version", f"protocol {msg.protocol} is not supported; this bridge speaks "
                                                 f"{P.PROTOCOL_VERSION}", "protocol", msg.id)
            client.hello, client.name = True, msg.client
            return R.wire(R.HelloReply(re=re, protocol=P.PROTOCOL_VERSION, bridge=BRIDGE_VERSION,
                                       backend=self.engine.backend.describe(), profile=self.profile.name,
                                       rate_hz=float(self.engine.config.rate_hz), auth_required=True))
        if not client.hello:
            raise P.ProtocolError("hello_first", "say hello first (protocol version check)", "type", msg.id)
        if t == "auth":
            wait_s = self.peer_failures.blocked_for_s(client.peer)
            if wait_s > 0:  # not checked: guesses from this address do not count while it waits
                client.auth_failures = MAX_AUTH_FAILURES
                raise P.ProtocolError("auth", f"too many wrong tokens from {client.peer}; try again in "
                                              f"{math.ceil(wait_s):.0f} s", "token", msg.id)
            if token_matches(self.token, msg.token):
                client.authed = True
                client.auth_failures = 0
                return R.wire(R.Ok(re=re, authenticated=True, status=R.BridgeStatus.model_construct(**self.status())))
            client.auth_failures += 1
            self.peer_failures.failed(client.peer)
            raise P.ProtocolError("auth", "wrong token", "token", msg.id)
        if not client.authed:
            raise P.ProtocolError("auth_required", "authenticate first (auth with the bridge's token)", "type", msg.id)
        if t == "estop":  # any authenticated client: safety first
            self.engine.submit("estop")
            return R.wire(R.Ok(re=re, state="estop"))
        if t == "heartbeat":
            if client is self.operator:
                self.engine.heartbeat()
            return R.wire(R.Ok(re=re, operator=client is self.operator))
        if t == "status":
            return self._status_message(re)
        if t == "subscribe":
            client.telemetry = msg.telemetry
            return R.wire(R.Ok(re=re, telemetry=client.telemetry))
        if t == "lease":
            return self._lease(client, msg)
        if client is not self.operator:
            holder = self.operator.label if self.operator else "nobody"
            raise P.ProtocolError("lease_required", f"{t} needs the operator lease (held by {holder})", "type", msg.id)
        if t == "push":
            return await self._push(client, msg)
        if t in ("start", "stop", "reset"):
            # answered with what the engine did on its next tick (10 ms at 100 Hz), awaited here:
            # what this client sends next waits for it, so an estop after a reset is taken after it
            if t == "start":
                self.engine.heartbeat()
            done, reasons, detail = await self._engine_command(t, msg.id)
            if not done:
                raise P.ProtocolError("refused", f"{t} refused: {'; '.join(reasons)}", "type", msg.id,
                                      reasons=reasons, state=detail)
            return R.wire(R.Ok(re=re, state=self.engine.state, detail=detail))
        if t == "disturb":
            if not self.engine.backend.simulated_time:
                raise P.ProtocolError("not_supported", "disturb is for the physics backend only", "type", msg.id)
            self.engine.submit("disturb", impulse_n_s=np.array(msg.impulse_n_s))
            return R.wire(R.Ok(re=re))
        raise P.ProtocolError("unknown_type", f"unhandled message type {t!r}", "type", msg.id)

    async def _engine_command(self, kind: str, re, **args) -> tuple[bool, list[str], str]:
        """Submit ``kind`` and wait for the engine's answer ``(done, reasons, detail)``. If the
        engine has not taken it within ``STAGE_TIMEOUT_S`` it is cancelled (never carried out
        later) and answered ``engine_timeout``."""
        loop = asyncio.get_running_loop()
        outcome: asyncio.Future = loop.create_future()

        def reply(done: bool, reasons: list[str], detail: str) -> None:  # engine thread
            loop.call_soon_threadsafe(lambda: outcome.done() or outcome.set_result((done, list(reasons), detail)))

        ticket = self.engine.new_ticket()
        self.engine.submit(kind, reply=reply, ticket=ticket, **args)
        try:
            return await asyncio.wait_for(asyncio.shield(outcome), STAGE_TIMEOUT_S)
        except asyncio.TimeoutError:
            if not ticket.cancel():  # taken in the very last moment: it is being carried out, its answer stands
                return await outcome
            what, undone = ("the set", "staged") if kind == "stage" else (f"the {kind}", "carried out")
            raise P.ProtocolError("engine_timeout", f"the engine did not take {what} within {STAGE_TIMEOUT_S:g} s "
                                                    f"(its loop is not running); it was not {undone}", "type",
                                  re) from None

    def _lease(self, client: Client, msg) -> dict:
        if msg.action == "release":
            if self.operator is client:
                self.operator = None
                self._broadcast_status()
            return R.wire(R.Ok(re=msg.id, operator=False))
        if self.operator is not None and self.operator is not client:
            if not msg.force:
                raise P.ProtocolError("lease_held", f"the operator lease is held by {self.operator.label}; "
                                                    "ask them, or take it with force", "action", msg.id)
            old = self.operator
            asyncio.ensure_future(self._send(old, R.wire(R.EventMessage(event="lease_lost", by=client.label))))
        self.operator = client
        self.engine.heartbeat()
        self._broadcast_status()
        return R.wire(R.Ok(re=msg.id, operator=True))

    async def _push(self, client: Client, msg) -> dict:
        """The verdict on a push. A refused one carries ``code`` (see :data:`protocol.REFUSAL_CODES`):
        ``invalid`` (the set fails its checks), ``robot_state`` (the engine will not stage it now:
        e-stop, fault, fall, or its starting motion changed during the check), ``lease`` (the
        lease went to another client during the check) or ``engine_timeout``."""
        loop = asyncio.get_running_loop()
        if self.engine.state in ("estop", "fault", "fallen"):
            reason = f"the robot is in {self.engine.state}: reset first"
            self.push_log.append({"version": msg.version, "accepted": False, "reasons": [reason], "time": time.time()})
            return R.wire(R.PushVerdict(re=msg.id, type="refused", code="robot_state", accepted=False,
                                        version=msg.version, reasons=[reason], errors=[], summary=None, changes=[]))
        previous = self.walk_params
        # Checked from where the engine will really start the ramp into it (taken in the
        # validator thread just before the check; Engine.transition_origin is thread-safe).
        verdict = await loop.run_in_executor(
            self._validator, lambda: validate_push(msg.params, msg.version, self.profile,
                                                   self.engine.transition_origin(), self.safety, previous,
                                                   self.engine_config, self._judge if self.safety.gate == "physics"
                                                   else None))
        code = "invalid"
        if verdict.accepted and client is not self.operator:  # the lease was taken meanwhile
            verdict.accepted, verdict.staged, code = False, None, "lease"
            holder = self.operator.label if self.operator else "nobody"
            verdict.reasons = [f"the operator lease went to {holder} while the set was checked"]
        applies = ""
        if verdict.accepted:
            # The answer is what the engine did with it on its next tick: it refuses a set whose
            # starting motion changed during the check, or any set after an e-stop / fault / fall.
            try:
                staged, reasons, applies = await self._engine_command("stage", msg.id, staged=verdict.staged)
                code = "robot_state"
            except P.ProtocolError as e:  # engine_timeout: cancelled, never staged
                staged, reasons, code = False, [e.message], e.code
            if not staged:
                verdict.accepted, verdict.reasons = False, list(reasons)
        self.push_log.append({"version": msg.version, "accepted": verdict.accepted, "reasons": verdict.reasons,
                              "time": time.time()})
        if not verdict.accepted:
            return R.wire(R.PushVerdict.model_construct(re=msg.id, type="refused", code=code, **verdict.to_dict()))
        self.walk_params = verdict.staged.gait.params
        return R.wire(R.PushVerdict.model_construct(re=msg.id, type="accepted", **verdict.to_dict(), applies=applies))

    def _judge(self, params: GaitParams, plan, stage2: bool):
        """The physics gate's verdict (validator thread): the set walked on this bridge's MuJoCo
        robot through this engine's ramps (~0.15 s of CPU), and with ``stage2`` the disturbance
        set (~1 s more)."""
        from .physics_rollout import PhysicsRobot
        from .physics_verdict import SimulationOptions, judge

        if self._physics_robot is None:
            self._physics_robot = PhysicsRobot(self.profile)
        options = SimulationOptions(walk_s=self.safety.physics_walk_s, engine=self.engine_config)
        return judge(self._physics_robot, params, plan, options, stage2=stage2).verdict

    # ------------------------------------------------------------------ outgoing
    def status(self) -> dict:
        s = self.engine.status()
        s["operator"] = self.operator.label if self.operator else None
        s["clients"] = sum(1 for c in list(self.clients) if c.authed)  # who can see the robot
        s["connections"] = len(self.clients)  # with those still to authenticate
        s["boot_id"] = self.boot_id
        s["bridge"] = BRIDGE_VERSION
        s["profile"] = self.profile.name
        # what a push must meet here (--min-margin; the ramps are the engine's): a dashboard
        # shows these, not its own defaults
        ec = self.engine_config
        s["safety"] = {"min_zmp_margin_m": self.safety.min_zmp_margin_m, "ramp_cycles": ec.ramp_cycles,
                       "stand_ramp_cycles": ec.stand_ramp_cycles, "entry_cycles": ec.entry_cycles,
                       "gate": self.safety.gate, "gate_rule": describe_policy(self.safety.gate)}
        return s

    def _on_engine_event(self, event: dict) -> None:  # engine thread
        log.info("engine event %s", event)
        if self._loop is None:
            return
        msg = R.wire(R.EventMessage.model_construct(**event))  # the engine's own values: typed where made
        try:
            self._loop.call_soon_threadsafe(self._broadcast, msg, True)
        except RuntimeError:
            pass  # the server loop is closed

    def _broadcast(self, msg: dict, with_status: bool = False) -> None:
        text = P.dumps(msg)
        for c in list(self.clients):
            if c.authed:
                asyncio.ensure_future(self._send_text(c, text))
        if with_status:
            self._broadcast_status()

    def _broadcast_status(self) -> None:
        self._broadcast(self._status_message())

    def _status_message(self, re=None) -> dict:
        """The status, as an answer to ``re`` or (None) unasked, with no ``re`` at all."""
        answer = {} if re is None else {"re": re}
        status = R.BridgeStatus.model_construct(**self.status())  # the engine's values (numpy ones too)
        return R.wire(R.StatusMessage.model_construct(status=status, **answer))

    async def _send_text(self, client: Client, text: str) -> None:
        try:
            await client.ws.send(text)
        except ConnectionClosed:
            pass

    async def _reader_clock(self) -> None:
        """Tell the engine this loop runs (it reads the heartbeats): see Engine.reader_ran."""
        while True:
            self.engine.reader_ran()
            await asyncio.sleep(READER_CLOCK_S)

    async def _telemetry_pump(self) -> None:
        # absolute deadlines on the loop's clock: a sleep(period) after the work would run slow
        loop = asyncio.get_running_loop()
        seq = self.engine.telemetry_seq
        period = 1.0 / P.TELEMETRY_HZ
        deadline = loop.time()
        failures, quiet_until = 0, deadline
        while True:
            now = loop.time()
            deadline = next_slot(deadline, now, period)
            await asyncio.sleep(deadline - now)
            samples = self.engine.samples_since(seq)
            if not samples:
                continue
            seq = samples[-1]["seq"]  # a batch that fails is dropped, not retried: a bad sample would fail each time
            try:
                self._send_telemetry(samples)
            except Exception:  # noqa: BLE001 - one bad batch must not end telemetry
                failures += 1
                if loop.time() >= quiet_until:  # a lasting fault: once per 10 s, with the count
                    log.exception("telemetry batch of %d samples dropped (%d so far)", len(samples), failures)
                    quiet_until = loop.time() + 10.0

    def _send_telemetry(self, samples: list[dict]) -> None:
        subs = [c for c in self.clients if c.authed and c.telemetry]
        if not subs:
            return
        text = P.dumps(R.wire(R.TelemetryMessage.model_construct(samples=samples, loop=self.loop_stats())))
        for c in subs:
            transport = c.ws.transport
            if transport is not None and transport.get_write_buffer_size() > SLOW_CLIENT_BYTES:
                continue  # it cannot keep up: it gets the next batch, not a backlog
            asyncio.ensure_future(self._send_text(c, text))

    def loop_stats(self) -> dict:
        return self.engine.loop_stats(STATS_TICKS)
