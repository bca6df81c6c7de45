"""Who the bridge lets in, and how much a connection may ask of it.

The bridge's network loop shares the machine with the engine's process and reads the
operator's heartbeats, so nothing on the robot's network may make it work without bound. The
rules, each a small object with an injectable clock for the tests:

* :class:`Admission`: at most ``max_connections`` open and ``max_unauthenticated`` of them not
  yet authenticated (``max_unauthenticated_per_peer`` from one address); one over is answered
  HTTP 503 before the websocket handshake (or closed 1013 if others came meanwhile), and in a
  flood, beyond the first few refusals a second, reset as soon as it is accepted (the bridge).
* :class:`PeerFailures`: wrong tokens counted per peer address across reconnects; after
  ``max_failures`` within ``window_s`` that address is refused without a token check until
  the window has passed (a guesser reconnecting got 134-369 tries a second).
* :class:`RateLimit`: a token bucket per connection for what an observer may ask (status,
  subscribe, ...); the operator's heartbeats and anyone's e-stop are never limited.

Before authentication a frame may be at most :data:`PREAUTH_MAX_BYTES` (a hello or an auth is
well under 1 kB): the websocket layer refuses a longer one from its header, unread.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

PREAUTH_MAX_BYTES = 4096
MAX_CONNECTIONS = 64
MAX_UNAUTHENTICATED = 16
MAX_UNAUTHENTICATED_PER_PEER = 8  # one address cannot fill every slot a dashboard elsewhere needs
CLOSE_TRY_LATER = 1013  # the websocket close code for "try again later"


@dataclass
class Admission:
    max_connections: int = MAX_CONNECTIONS
    max_unauthenticated: int = MAX_UNAUTHENTICATED
    max_unauthenticated_per_peer: int = MAX_UNAUTHENTICATED_PER_PEER

    def refusal(self, open_connections: int, unauthenticated: int, unauthenticated_from_peer: int = 0) -> str | None:
        """Why a new connection is refused (it would be one more), or None to take it."""
        if open_connections >= self.max_connections:
            return f"too many connections ({open_connections}; at most {self.max_connections})"
        if unauthenticated >= self.max_unauthenticated:
            return (f"too many connections that have not authenticated ({unauthenticated}; at most "
                    f"{self.max_unauthenticated})")
        if unauthenticated_from_peer >= self.max_unauthenticated_per_peer:
            return (f"too many connections from this address that have not authenticated "
                    f"({unauthenticated_from_peer}; at most {self.max_unauthenticated_per_peer})")
        return None


@dataclass
class PeerFailures:
    max_failures: int = 10
    window_s: float = 60.0
    clock: Callable[[], float] = time.monotonic
    _failures: dict[str, deque] = field(default_factory=dict)

    def _recent(self, peer: str) -> deque:
        times = self._failures.get(peer)
        if times is None:
            return deque()
        cutoff = self.clock() - self.window_s
        while times and times[0] < cutoff:
            times.popleft()
        if not times:
            del self._failures[peer]
        return times

    def blocked_for_s(self, peer: str) -> float:
        """How long ``peer`` must wait before a token of its is checked again (0: not blocked)."""
        times = self._recent(peer)
        if len(times) < self.max_failures:
            return 0.0
        return max(0.0, times[-self.max_failures] + self.window_s - self.clock())

    def failed(self, peer: str) -> None:
        if len(self._failures) > 10_000:  # a flood of addresses: keep the memory bounded
            self._failures.clear()
        self._failures.setdefault(peer, deque(maxlen=self.max_failures)).append(self.clock())


@dataclass
class RateLimit:
    """A token bucket: ``rate_hz`` requests a second on average, bursts of ``burst``."""

    rate_hz: float = 50.0  # a client's heartbeats (10/s) and a panel's status polls fit well within it
    burst: float = 100.0
    clock: Callable[[], float] = time.monotonic
    _tokens: float = -1.0
    _last: float = 0.0

    def allow(self) -> bool:
        now = self.clock()
        if self._tokens < 0:
            self._tokens, self._last = self.burst, now
        self._tokens = min(self.burst, self._tokens + (now - self._last) * self.rate_hz)
        self._last = now
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        return False


def set_frame_limit(ws, max_bytes: int) -> None:
    """The largest frame the websocket connection ``ws`` reads from now on. websockets 16
    names it ``max_message_size`` on the protocol object, 14 and 15 ``max_size``."""
    protocol = ws.protocol
    if hasattr(protocol, "max_message_size"):
        protocol.max_message_size = max_bytes
    else:
        protocol.max_size = max_bytes
