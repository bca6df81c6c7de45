"""The bridge's listening sockets, accepted at a bounded rate.

asyncio's own server accepts connections as fast as they come and builds a transport, a
protocol and a task for each, even for one the caps reset at once: one process flooding the
bridge with connections (1100 a second, each reset) pushed the operator's heartbeat round
trip to 160 ms p99 and 340 ms at worst, and tripped the watchdog. Here at most ``rate_hz``
connections a second are accepted (bursts of ``burst``); beyond, the sockets are not read
until the next token, and the kernel holds the rest in its backlog (and drops SYNs beyond it,
which senders retry after a second). A flood then costs the network loop a bounded amount of
work a second, whatever its rate. A connection the bridge turns away at accept is reset at
once (SO_LINGER 0), before any protocol object exists.

:class:`BoundedListener` stands where websockets expects an :class:`asyncio.Server` (the
``wrap`` the websockets server documents for a server it did not create): ``sockets``,
``close``, ``wait_closed``, ``is_serving``, ``get_loop``. :class:`CuttingConnection` is the
connection it makes: one whose peer will not finish a close is cut at the deadline.
"""

from __future__ import annotations

import asyncio
import errno
import logging
import socket
import struct
import time
from typing import Callable

from websockets.asyncio.server import ServerConnection

log = logging.getLogger("gaitdeck.bridge")

#: errors of accept() that mean "this process or machine is out of something": pause a second
#: (as asyncio does) rather than spin on a readable socket
_RESOURCE_ERRNOS = {errno.EMFILE, errno.ENFILE, errno.ENOBUFS, errno.ENOMEM}
RESOURCE_PAUSE_S = 1.0
_LINGER_RESET = struct.pack("ii", 1, 0)


def listening_sockets(host: str, port: int, backlog: int) -> list[socket.socket]:
    """Non-blocking TCP sockets listening on every address of ``host`` (``localhost`` is two,
    ``0.0.0.0`` one), all on one port (the first one's when ``port`` is 0)."""
    infos = socket.getaddrinfo(host or None, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    socks: list[socket.socket] = []
    seen = set()
    try:
        for family, type_, proto, _, address in infos:
            if (family, address[0]) in seen:
                continue
            seen.add((family, address[0]))
            s = socket.socket(family, type_, proto)
            socks.append(s)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if family == socket.AF_INET6:
                s.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 1)
            if port == 0 and len(socks) > 1:
                address = (address[0], socks[0].getsockname()[1], *address[2:])
            s.bind(address)
            s.listen(backlog)
            s.setblocking(False)
    except OSError:
        for s in socks:
            s.close()
        raise
    return socks


class BoundedListener:
    """Accepts on ``sockets`` at most ``rate_hz`` connections a second (bursts of ``burst``).
    ``turn_away(peer_address)`` True resets one as soon as it is accepted; the others are
    given to ``factory``'s protocol (``loop.connect_accepted_socket``)."""

    def __init__(self, sockets: list[socket.socket], factory: Callable, turn_away: Callable[[object], bool],
                 rate_hz: float, burst: int, clock: Callable[[], float] = time.monotonic):
        self.sockets = sockets
        self.factory = factory
        self.turn_away = turn_away
        self.rate_hz, self.burst = float(rate_hz), int(burst)
        self.clock = clock
        self._tokens, self._last = float(burst), clock()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._paused: asyncio.TimerHandle | None = None
        self._serving = False
        self._pending: set[asyncio.Task] = set()
        self._closed = asyncio.Event()
        self.accepted = 0
        self.reset = 0
        self.pauses = 0  # how often the budget ran out (the kernel held the rest)
        self._resource_logged = 0.0

    # --- what websockets' Server calls on the server it wraps
    def get_loop(self) -> asyncio.AbstractEventLoop:
        assert self._loop is not None
        return self._loop

    def is_serving(self) -> bool:
        return self._serving

    def close(self) -> None:
        if self._closed.is_set():
            return
        self._serving = False
        self._unwatch()
        if self._paused is not None:
            self._paused.cancel()
            self._paused = None
        for s in self.sockets:
            s.close()
        self._closed.set()

    async def wait_closed(self) -> None:
        await self._closed.wait()
        if self._pending:
            await asyncio.wait(list(self._pending))

    # --- accepting
    def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._serving = True
        self._watch()

    def _watch(self) -> None:
        for s in self.sockets:
            self._loop.add_reader(s.fileno(), self._readable, s)

    def _unwatch(self) -> None:
        if self._loop is None:
            return
        for s in self.sockets:
            if s.fileno() >= 0:
                self._loop.remove_reader(s.fileno())

    def _pause(self, seconds: float) -> None:
        self._unwatch()
        self._paused = self._loop.call_later(seconds, self._resume)

    def _resume(self) -> None:
        self._paused = None
        if self._serving:
            self._watch()

    def _refill(self) -> None:
        now = self.clock()
        self._tokens = min(float(self.burst), self._tokens + (now - self._last) * self.rate_hz)
        self._last = now

    def _readable(self, sock: socket.socket) -> None:
        self._refill()
        while self._tokens >= 1.0:
            try:
                conn, address = sock.accept()
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionAbortedError:
                continue
            except OSError as e:
                if e.errno in _RESOURCE_ERRNOS:
                    if self.clock() - self._resource_logged > 10.0:
                        self._resource_logged = self.clock()
                        log.warning("cannot accept connections (%s): pausing %g s", e.strerror, RESOURCE_PAUSE_S)
                    self._pause(RESOURCE_PAUSE_S)
                    return
                raise
            self._tokens -= 1.0
            if self.turn_away(address):
                self.reset += 1
                conn.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, _LINGER_RESET)
                conn.close()
                continue
            self.accepted += 1
            conn.setblocking(False)
            task = self._loop.create_task(self._connect(conn))
            self._pending.add(task)
            task.add_done_callback(self._pending.discard)
        self.pauses += 1  # out of tokens: the kernel keeps the rest until one is back
        self._pause((1.0 - self._tokens) / self.rate_hz)

    async def _connect(self, conn: socket.socket) -> None:
        try:
            await self._loop.connect_accepted_socket(self.factory, conn)
        except OSError as e:  # the peer went before its transport was made
            log.debug("an accepted connection failed before it opened: %s", e)
            conn.close()


#: how long a peer that has not authenticated gets to finish a close (websockets' default, 10 s,
#: let one flooding unread frames be read for 10 s after its connection had failed)
PREAUTH_CLOSE_TIMEOUT_S = 1.0
CLOSE_TIMEOUT_S = 10.0


class CuttingConnection(ServerConnection):
    """A websocket connection whose closing the peer does not finish is cut (TCP abort) once
    ``close_timeout`` has passed: websockets enforces that deadline only when this side sends
    or closes, so a peer that failed the protocol (a frame over the limit) and goes on sending
    was read until something else closed it. Until :meth:`trusted` (the client authenticated)
    the deadline is ``PREAUTH_CLOSE_TIMEOUT_S``, and a connection this side failed is closed
    as soon as its close frame is sent, unread."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, close_timeout=PREAUTH_CLOSE_TIMEOUT_S, **kwargs)
        self._cut: asyncio.TimerHandle | None = None
        self._trusted = False

    def trusted(self) -> None:
        self._trusted = True
        self.close_timeout = CLOSE_TIMEOUT_S

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        if self._cut is not None or not self.protocol.close_expected():
            return
        if not self._trusted and self.protocol.close_rcvd is None:
            # this side failed it (a frame over the limit): flush our close frame and go,
            # reading nothing more (its peer's close would be the only thing worth reading)
            self.transport.close()
            return
        self._cut = self.loop.call_later(self.close_timeout, self.transport.abort)

    def connection_lost(self, exc: Exception | None) -> None:
        if self._cut is not None:
            self._cut.cancel()
        super().connection_lost(exc)


class SummarisedHandshakeFailures(logging.Filter):
    """websockets logs each failed opening handshake at ERROR with its traceback (~30 lines):
    a flood of half-made connections filled the bridge's log at 1.5 kB a second, and a log
    nobody drains (a full pipe) then blocked the network loop. This filter lets through one
    line every ``every_s`` that counts them and names the last cause, without the traceback."""

    def __init__(self, every_s: float = 10.0, clock: Callable[[], float] = time.monotonic):
        super().__init__()
        self.every_s, self.clock = every_s, clock
        self.failed = 0  # since the start
        self._unreported = 0
        self._reported_at = -float("inf")

    def filter(self, record: logging.LogRecord) -> bool:
        if record.msg != "opening handshake failed":
            return True
        self.failed += 1
        self._unreported += 1
        now = self.clock()
        if now - self._reported_at < self.every_s:
            return False
        exc = record.exc_info[1] if record.exc_info else None
        cause = f"{type(exc).__name__}: {exc}"[:120] if exc is not None else "unknown"
        record.msg, record.args = "%d opening handshakes failed (%d since the start; the last: %s)", (
            self._unreported, self.failed, cause)
        record.exc_info, record.exc_text, record.levelno, record.levelname = None, None, logging.WARNING, "WARNING"
        self._unreported, self._reported_at = 0, now
        return True
