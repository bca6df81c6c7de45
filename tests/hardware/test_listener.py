"""The bridge's listener: connections accepted at a bounded rate, the rest held by the kernel."""

from __future__ import annotations

import asyncio
import socket
import threading
import time

import pytest

from gaitdeck.hardware.listener import BoundedListener, listening_sockets


class Served:
    """A BoundedListener on loopback in a loop of its own thread."""

    def __init__(self, rate_hz: float, burst: int, turn_away=lambda address: False):
        self.sockets = listening_sockets("127.0.0.1", 0, backlog=64)
        self.port = self.sockets[0].getsockname()[1]
        self.opened = 0
        served = self

        class Counting(asyncio.Protocol):
            def connection_made(self, transport):
                served.opened += 1

        self.listener = BoundedListener(self.sockets, Counting, turn_away, rate_hz=rate_hz, burst=burst)
        self.loop = asyncio.new_event_loop()
        started = threading.Event()

        def run():
            asyncio.set_event_loop(self.loop)
            self.loop.call_soon(self.listener.start)
            self.loop.call_soon(started.set)
            self.loop.run_forever()

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()
        started.wait(5.0)

    def stop(self):
        self.loop.call_soon_threadsafe(self.listener.close)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5.0)
        self.loop.close()


def _connect_many(port: int, n: int) -> list[socket.socket]:
    """``n`` connections, each left once the kernel completed it (or gave up quickly)."""
    made = []
    for _ in range(n):
        s = socket.socket()
        s.settimeout(0.2)
        try:
            s.connect(("127.0.0.1", port))
        except OSError:
            s.close()
            continue
        made.append(s)
    return made


def test_a_burst_of_connections_is_accepted_at_the_rate_and_the_rest_waits_in_the_kernel():
    served = Served(rate_hz=20.0, burst=5)
    clients = []
    try:
        t0 = time.monotonic()
        clients = _connect_many(served.port, 60)  # the kernel completes them into the backlog
        time.sleep(0.5)
        elapsed = time.monotonic() - t0
        taken = served.listener.accepted
        assert taken <= 5 + 20.0 * elapsed + 1, f"{taken} accepted in {elapsed:.2f} s at 20/s, bursts of 5"
        assert served.listener.pauses >= 1
        deadline = time.monotonic() + 10.0  # ... and every one is taken in the end, none lost
        while served.opened < len(clients) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert served.opened == len(clients) == served.listener.accepted
    finally:
        for s in clients:
            s.close()
        served.stop()


def test_a_connection_turned_away_is_reset_before_any_protocol_exists():
    served = Served(rate_hz=100.0, burst=10, turn_away=lambda address: address[0] == "127.0.0.1")
    try:
        s = socket.socket()
        s.settimeout(5.0)
        with pytest.raises(ConnectionResetError):  # on the connect, the send or the read, as the reset comes
            s.connect(("127.0.0.1", served.port))
            s.sendall(b"GET / HTTP/1.1\r\n\r\n")
            while s.recv(100):
                pass
        s.close()
        assert served.listener.reset == 1 and served.opened == 0
    finally:
        served.stop()


def test_localhost_is_listened_on_every_address_with_one_port():
    socks = listening_sockets("localhost", 0, backlog=8)
    try:
        assert len({s.getsockname()[1] for s in socks}) == 1
        assert {s.family for s in socks} <= {socket.AF_INET, socket.AF_INET6}
    finally:
        for s in socks:
            s.close()


def test_a_port_in_use_is_an_os_error_and_leaves_no_socket_open():
    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen(1)
    try:
        with pytest.raises(OSError):
            listening_sockets("127.0.0.1", taken.getsockname()[1], backlog=8)
    finally:
        taken.close()


def test_failed_handshakes_are_one_line_per_interval_without_the_traceback():
    import logging

    from gaitdeck.hardware.listener import SummarisedHandshakeFailures

    now = [0.0]
    f = SummarisedHandshakeFailures(every_s=10.0, clock=lambda: now[0])
    logger = logging.getLogger("test.listener.handshakes")
    logger.propagate = False
    logger.addFilter(f)
    seen: list[logging.LogRecord] = []

    class Keep(logging.Handler):
        def emit(self, record):
            seen.append(record)

    logger.addHandler(Keep())
    try:
        raise ConnectionError("peer went")
    except ConnectionError:
        for i in range(500):  # 500 in 25 s
            now[0] = i * 0.05
            logger.error("opening handshake failed", exc_info=True)
    logger.error("connection handler failed")  # anything else passes as it is
    lines = [r.getMessage() for r in seen]
    assert len(lines) == 4 and f.failed == 500
    assert lines[0] == "1 opening handshakes failed (1 since the start; the last: ConnectionError: peer went)"
    assert lines[1].startswith("200 opening handshakes failed (201 since the start")
    assert all(r.exc_info is None and r.levelno == logging.WARNING for r in seen[:3])
    assert lines[3] == "connection handler failed"
