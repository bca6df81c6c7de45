"""The pty line of an emulated chain: a thread reads instructions, feeds the bus, writes replies on time.

The servos hear only the baud rate their Baud Rate register says; the server reads the rate the
controller set on the pty (``tcgetattr`` on the master returns the slave's settings), so a port
opened at the wrong rate gets no answers, as on a real bus. A partial packet is dropped after
``inter_byte_timeout_s`` of silence, so noise that looks like a header delays the next packet but
does not swallow it.
"""

from __future__ import annotations

import errno
import heapq
import os
import select
import termios
import threading
import time
import tty

from .bus import BusEmulator

__all__ = ["LineServer"]


_TERMIOS_BAUD = {getattr(termios, f"B{b}"): b for b in (
    9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000, 1152000, 1500000, 2000000,
    2500000, 3000000, 3500000, 4000000) if hasattr(termios, f"B{b}")}


class LineServer:
    """Owns the pty pair; a thread reads instructions, feeds the bus, writes replies on time."""

    def __init__(self, bus: BusEmulator):
        self.bus = bus
        self.master, self.slave = os.openpty()
        tty.setraw(self.master)
        tty.setraw(self.slave)  # raw on both sides: no echo, no CR/LF translation
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)
        self._wake_r, self._wake_w = os.pipe()
        self._stop = threading.Event()
        self._barriers: list[threading.Event] = []
        self._barrier_lock = threading.Lock()
        self._pending: list[tuple[float, int, bytes]] = []
        self._n = 0
        self._thread = threading.Thread(target=self._run, name=f"servo-chain {self.path}", daemon=True)
        self.error: BaseException | None = None

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        try:
            os.write(self._wake_w, b"x")
        except OSError:
            pass
        self._thread.join(timeout=2.0)
        for fd in (self.master, self.slave, self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass

    def drain(self, timeout_s: float) -> bool:
        """Wait until every byte the controller wrote before this call has been processed."""
        done = threading.Event()
        with self._barrier_lock:
            self._barriers.append(done)
        os.write(self._wake_w, b"d")
        return done.wait(timeout_s)

    def _push(self, outs: list[tuple[float, bytes]]) -> None:
        for at, data in outs:
            self._n += 1
            heapq.heappush(self._pending, (at, self._n, data))

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as e:  # kept for the chain to report
            self.error = e

    def _loop(self) -> None:
        bus, ibt = self.bus, self.bus.cfg.inter_byte_timeout_s
        last_rx = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            timeout = 0.05
            if self._pending:
                timeout = min(timeout, self._pending[0][0] - now)
            if bus.stream.pending:
                timeout = min(timeout, last_rx + ibt - now)
            ready, _, _ = select.select([self.master, self._wake_r], [], [], max(0.0, timeout))
            now = time.monotonic()
            with self._barrier_lock:
                barriers, self._barriers = self._barriers, []
            got = False
            if self.master in ready or barriers:
                while True:  # drain what is there (all of it when a barrier waits)
                    data = self._read()
                    if not data:
                        break
                    got = True
                    last_rx = now
                    baud = self._line_baud()
                    with bus.lock:
                        if baud:
                            bus.line_baud = baud
                        self._push(bus.receive(data, now))
                    if not barriers:
                        break
            if not got and bus.stream.pending and now - last_rx >= ibt:
                with bus.lock:
                    self._push(bus.resync(now))
            if self._wake_r in ready:
                os.read(self._wake_r, 64)
            self._deliver(time.monotonic())
            for done in barriers:  # after delivery: replies due now are on the line when sync() returns
                done.set()

    def _read(self) -> bytes:
        try:
            return os.read(self.master, 65536)
        except BlockingIOError:
            return b""
        except OSError as e:  # EIO: nobody has the slave open (we keep one fd, so rare)
            if e.errno != errno.EIO:
                raise
            time.sleep(0.001)
            return b""

    def _line_baud(self) -> int | None:
        """The bit rate the controller set on the slave (tcgetattr on the master reads the slave's
        settings). None for a custom rate (BOTHER): the chain's baud rate is assumed then."""
        try:
            return _TERMIOS_BAUD.get(termios.tcgetattr(self.master)[5])
        except termios.error:
            return None

    def _deliver(self, now: float) -> None:
        while self._pending and self._pending[0][0] <= now:
            _, _, data = heapq.heappop(self._pending)
            try:
                n = os.write(self.master, data)
            except BlockingIOError:
                n = 0
            with self.bus.lock:
                if n == len(data):
                    self.bus.replies_delivered += 1
                    self.bus.bytes_out += n
                else:  # the controller does not read: the line buffer is full
                    self.bus.replies_dropped += 1
                    self.bus.bytes_out += n
