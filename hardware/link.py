"""The link process: a client's WebSocket to one bridge, held in a process of its own.

The dashboard's interpreter also runs the gait analysis and serialises the 3D scene for each
page; on a busy machine a heartbeat thread there waits for the GIL long enough for the
bridge's watchdog (0.5 s) to stand a robot nobody asked to stop. ``BridgeClient(...,
link=True)`` therefore starts ``python -m gaitdeck.hardware.link`` and speaks to it over a
socket pair; this process holds the WebSocket to the bridge and

- forwards every frame both ways unchanged (hello, auth and the token pass through: it holds
  no secret and decides nothing about authentication);
- sends the operator's heartbeats itself, on its own clock (absolute deadlines, every
  ``--period`` s), without waiting for their answers, once the bridge accepted the token;
- answers the client's own heartbeats itself, with its statistics (round trip to the bridge,
  gaps between its heartbeats, gaps between what it heard from the client);
- holds back what the client sends while a push of this link is being validated, except the
  messages the bridge lets overtake a push (``protocol.OVERTAKE``), until the verdict comes:
  the bridge would queue them anyway, and its reader would then sit behind the push and leave
  the heartbeats unread;
- stops heartbeating while the client is silent for more than ``--silence`` s (a hung
  dashboard must not walk the robot on), and closes the bridge link at once when the client
  closes the pair or its process dies (the pair's end closes, or the parent pid changes), so
  the watchdog stands the robot then.

The pair carries frames ``kind (1 byte) + length (4 bytes, big endian) + payload``: ``T`` a
text frame (UTF-8), ``B`` a binary frame, ``O`` the link is open (JSON: pid), ``X`` closed
(JSON: code and reason; either side).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import struct
import subprocess
import sys
import threading
from collections import deque

HEADER = struct.Struct(">cI")
TEXT, BINARY, OPEN, CLOSED = b"T", b"B", b"O", b"X"
#: the client silent this long: the link stops heartbeating (the watchdog stands the robot)
DASHBOARD_SILENCE_S = 3.0
#: time given to the link process to start (a Python interpreter on a loaded machine) [s]
START_TIMEOUT_S = 20.0
HEARTBEAT_ID = "link-hb-"  # the client's ids are integers: these never collide with them
RTT_WINDOW = 1000


def frame(kind: bytes, payload: bytes) -> bytes:
    return HEADER.pack(kind, len(payload)) + payload


def _closed_frame(code: int, reason: str) -> bytes:
    return frame(CLOSED, json.dumps({"code": code, "reason": reason}).encode())


# ---------------------------------------------------------------------------- the client's end


class LinkTransport:
    """The client's end of a link process, shaped like a ``websockets`` sync connection:
    ``send(text)``, iteration over the frames, ``close(code, reason)``. Iteration ends with
    ``ConnectionError(reason)`` when the bridge link closed, and quietly after ``close()``."""

    def __init__(self, proc: subprocess.Popen, sock: socket.socket):
        self.proc, self._sock = proc, sock
        self._rfile = sock.makefile("rb")
        self._send_lock = threading.Lock()
        self._closing = False

    @classmethod
    def open(cls, url: str, open_timeout_s: float, period_s: float, protocol: int,
             overtake: frozenset[str], silence_s: float = DASHBOARD_SILENCE_S) -> "LinkTransport":
        """Start the link process and wait until it reached the bridge. Raises
        ``ConnectionError`` (the bridge could not be reached, the process failed) or
        ``TimeoutError``."""
        mine, theirs = socket.socketpair()
        try:
            proc = subprocess.Popen(
                [sys.executable, "-m", "gaitdeck.hardware.link", "--url", url, "--fd", str(theirs.fileno()),
                 "--parent-pid", str(os.getpid()), "--open-timeout", repr(open_timeout_s), "--period", repr(period_s),
                 "--protocol", str(protocol), "--overtake", ",".join(sorted(overtake)), "--silence", repr(silence_s)],
                pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, close_fds=True,
                # no Ctrl-C from the terminal (the client closes it in order); its own CPU share
                # where the kernel groups by session (autogroup)
                start_new_session=True)
        except OSError:
            mine.close()
            raise
        finally:
            theirs.close()
        link = cls(proc, mine)
        mine.settimeout(open_timeout_s + START_TIMEOUT_S)
        try:
            kind, payload = link._read()
        except (OSError, ConnectionError) as e:
            link.close()
            if isinstance(e, TimeoutError):
                raise TimeoutError(f"the link process did not reach {url} within "
                                   f"{open_timeout_s + START_TIMEOUT_S:g} s") from None
            raise
        if kind != OPEN:
            link.close()
            raise ConnectionError(json.loads(payload).get("reason", "the link process failed") if kind == CLOSED
                                  else f"the link process sent {kind!r} first")
        mine.settimeout(None)
        return link

    def _read(self) -> tuple[bytes, bytes]:
        head = self._rfile.read(HEADER.size)
        if len(head) < HEADER.size:
            raise ConnectionError("the link process ended")
        kind, n = HEADER.unpack(head)
        payload = self._rfile.read(n)
        if len(payload) < n:
            raise ConnectionError("the link process ended")
        return kind, payload

    def __iter__(self):
        while True:
            try:
                kind, payload = self._read()
            except (OSError, ValueError, ConnectionError):
                if self._closing:
                    return
                raise
            if kind == TEXT:
                yield payload.decode("utf-8", errors="replace")
            elif kind == BINARY:
                yield payload
            elif kind == CLOSED:
                if self._closing:
                    return
                raise ConnectionError(json.loads(payload).get("reason") or "the bridge closed the link")

    def send(self, text: str) -> None:
        with self._send_lock:
            self._sock.sendall(frame(TEXT, text.encode()))

    def close(self, code: int = 1000, reason: str = "") -> None:
        """Close the bridge link (the link process closes the WebSocket with ``code`` and
        exits). Returns at once; the process is reaped in the background."""
        if self._closing:
            return
        self._closing = True
        try:
            with self._send_lock:
                self._sock.sendall(_closed_frame(code, reason))
        except OSError:
            pass
        try:
            self._sock.shutdown(socket.SHUT_WR)  # the link sees the end even if the frame was lost
        except OSError:
            pass
        threading.Thread(target=self._reap, name="gaitdeck-link-reap", daemon=True).start()

    def _reap(self) -> None:
        try:
            self.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5.0)
        finally:
            self._rfile.close()
            self._sock.close()


# ---------------------------------------------------------------------------- the link process


def _percentile(sorted_values: list[float], q: float) -> float | None:
    if not sorted_values:
        return None
    k = min(len(sorted_values) - 1, max(0, round(q / 100 * (len(sorted_values) - 1))))
    return sorted_values[k]


class Link:
    """The process's state and its four tasks (client -> bridge, bridge -> client, heartbeats,
    parent watch)."""

    def __init__(self, args):
        self.url, self.period_s, self.silence_s = args.url, args.period, args.silence
        self.protocol, self.overtake = args.protocol, frozenset(filter(None, args.overtake.split(",")))
        self.parent_pid = args.parent_pid
        self.open_timeout_s = args.open_timeout
        self.sock = socket.socket(fileno=args.fd)
        self.ws = None
        self.writer: asyncio.StreamWriter | None = None
        self.authenticated = False
        self.operator: bool | None = None
        self.pushes: set = set()  # ids of this link's pushes without a verdict yet
        self.held: deque[str] = deque()  # the client's frames held behind them
        self.sent: dict[str, float] = {}  # heartbeat id -> loop time sent
        self.rtt_s: deque[float] = deque(maxlen=RTT_WINDOW)
        self.hb_sent = self.hb_answered = 0
        self.max_send_gap_s = 0.0
        self.heard = 0.0  # loop time of the client's last frame
        self.max_client_gap_s = 0.0
        self.silent = False

    # -- to the client
    def to_client(self, kind: bytes, payload: bytes) -> None:
        if self.writer is not None and not self.writer.is_closing():
            self.writer.write(frame(kind, payload))

    def stats(self) -> dict:
        rtt = sorted(self.rtt_s)
        ms = lambda v: None if v is None else v * 1e3  # noqa: E731
        return {"rtt_ms": ms(self.rtt_s[-1] if self.rtt_s else None), "rtt_p50_ms": ms(_percentile(rtt, 50)),
                "rtt_p99_ms": ms(_percentile(rtt, 99)), "rtt_max_ms": ms(rtt[-1] if rtt else None),
                "heartbeats_sent": self.hb_sent, "heartbeats_answered": self.hb_answered,
                "max_heartbeat_gap_ms": self.max_send_gap_s * 1e3, "max_client_gap_ms": self.max_client_gap_s * 1e3,
                "client_silent": self.silent, "pid": os.getpid()}

    # -- tasks
    async def from_client(self, reader: asyncio.StreamReader) -> str:
        loop = asyncio.get_running_loop()
        while True:
            try:
                head = await reader.readexactly(HEADER.size)
                kind, n = HEADER.unpack(head)
                payload = await reader.readexactly(n)
            except (asyncio.IncompleteReadError, ConnectionError):
                return "the client ended"
            now = loop.time()
            if self.heard:
                self.max_client_gap_s = max(self.max_client_gap_s, now - self.heard)
            self.heard = now
            if kind == CLOSED:
                doc = json.loads(payload)
                await self.ws.close(int(doc.get("code", 1000)), str(doc.get("reason", ""))[:120])
                return "closed by the client"
            if kind != TEXT:
                continue
            text = payload.decode()
            try:
                msg = json.loads(text)
            except ValueError:
                msg = None
            if isinstance(msg, dict) and msg.get("type") == "heartbeat":
                self.to_client(TEXT, json.dumps({"v": self.protocol, "type": "ok", "re": msg.get("id"),
                                                 "operator": self.operator, "link": self.stats()}).encode())
                continue
            kind_ = msg.get("type") if isinstance(msg, dict) else None
            if self.pushes and kind_ not in self.overtake:
                self.held.append(text)
                continue
            await self.forward(text, msg)

    async def forward(self, text: str, msg) -> None:
        if isinstance(msg, dict) and msg.get("type") == "push":
            self.pushes.add(msg.get("id"))
        await self.ws.send(text)

    async def from_bridge(self) -> str:
        from websockets.exceptions import ConnectionClosed

        loop = asyncio.get_running_loop()
        try:
            async for raw in self.ws:
                if isinstance(raw, bytes):
                    self.to_client(BINARY, raw)
                    continue
                if '"re"' in raw:  # an answer (telemetry, events and status never carry "re")
                    try:
                        msg = json.loads(raw)
                    except ValueError:
                        msg = None
                    re = msg.get("re") if isinstance(msg, dict) else None
                    if isinstance(re, str) and re.startswith(HEARTBEAT_ID):
                        t_sent = self.sent.pop(re, None)
                        if t_sent is not None:
                            self.rtt_s.append(loop.time() - t_sent)
                            self.hb_answered += 1
                        if isinstance(msg.get("operator"), bool):
                            self.operator = msg["operator"]
                        continue
                    if isinstance(msg, dict) and msg.get("authenticated") is True:
                        self.authenticated = True
                    if re is not None and re in self.pushes:
                        self.to_client(TEXT, raw.encode())
                        self.pushes.discard(re)
                        while self.held and not self.pushes:  # in order; a held push holds the rest again
                            text = self.held.popleft()
                            try:
                                held = json.loads(text)
                            except ValueError:
                                held = None
                            await self.forward(text, held)
                        continue
                self.to_client(TEXT, raw.encode())
        except ConnectionClosed as e:
            return str(e)
        return "the bridge closed the link"

    async def heartbeats(self) -> None:
        from websockets.exceptions import ConnectionClosed

        loop = asyncio.get_running_loop()
        deadline = loop.time()
        last_sent = None
        for n in range(1, 1 << 62):
            deadline += self.period_s
            now = loop.time()
            if deadline < now:  # held past a slot: the next one from now, no burst
                deadline = now
            await asyncio.sleep(deadline - now)
            if not self.authenticated:
                continue
            now = loop.time()
            silent = now - self.heard > self.silence_s
            if silent != self.silent:
                self.silent = silent
                print(f"gaitdeck link: the client {'is silent for more than' if silent else 'is back after'} "
                      f"{self.silence_s:g} s: heartbeats {'stopped' if silent else 'resumed'}", file=sys.stderr,
                      flush=True)
            if silent:
                last_sent = None
                continue
            hid = f"{HEARTBEAT_ID}{n}"
            self.sent[hid] = now
            if len(self.sent) > 100:  # unanswered ones do not pile up
                self.sent.pop(next(iter(self.sent)))
            if last_sent is not None:
                self.max_send_gap_s = max(self.max_send_gap_s, now - last_sent)
            last_sent = now
            self.hb_sent += 1
            try:
                await self.ws.send(json.dumps({"v": self.protocol, "type": "heartbeat", "id": hid}))
            except ConnectionClosed:
                await asyncio.Future()  # the reader reports why the link closed

    async def parent_watch(self) -> str:
        while os.getppid() == self.parent_pid:
            await asyncio.sleep(0.1)
        return "the client's process died"

    async def run(self) -> int:
        from websockets.asyncio.client import connect

        reader, self.writer = await asyncio.open_connection(sock=self.sock)
        try:
            self.ws = await connect(self.url, open_timeout=self.open_timeout_s, max_size=None, close_timeout=1.0)
        except Exception as e:  # noqa: BLE001 - any failure to reach the bridge goes back to the client
            self.writer.write(_closed_frame(1006, str(e) or type(e).__name__))
            await self.writer.drain()
            return 1
        self.heard = asyncio.get_running_loop().time()
        self.to_client(OPEN, json.dumps({"pid": os.getpid()}).encode())
        tasks = {asyncio.create_task(c) for c in (self.from_client(reader), self.from_bridge(), self.heartbeats(),
                                                  self.parent_watch())}
        done, pending = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        for t in pending:
            t.cancel()
        why = next((t.result() for t in done if not t.cancelled() and t.exception() is None), None)
        if why is None:
            why = next((repr(t.exception()) for t in done if not t.cancelled() and t.exception() is not None), "")
        await self.ws.close()  # at once: no more heartbeats; the watchdog stands a walking robot
        self.to_client(CLOSED, json.dumps({"code": 1000, "reason": why}).encode())
        try:
            await asyncio.wait_for(self.writer.drain(), 1.0)
        except (OSError, asyncio.TimeoutError):
            pass
        return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m gaitdeck.hardware.link", description=__doc__.split("\n")[0])
    parser.add_argument("--url", required=True)
    parser.add_argument("--fd", type=int, required=True, help="this end of the socket pair to the client")
    parser.add_argument("--parent-pid", type=int, required=True)
    parser.add_argument("--open-timeout", type=float, default=5.0)
    parser.add_argument("--period", type=float, required=True, help="heartbeat period [s]")
    parser.add_argument("--protocol", type=int, required=True)
    parser.add_argument("--overtake", required=True, help="message types that do not wait for a push")
    parser.add_argument("--silence", type=float, default=DASHBOARD_SILENCE_S)
    args = parser.parse_args(argv)
    try:
        return asyncio.run(Link(args).run())
    except KeyboardInterrupt:  # its own session: only a signal sent to it on purpose
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
