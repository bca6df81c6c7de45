"""The bridge's admission rules as pure objects on a fake clock."""

from __future__ import annotations

from gaitdeck.hardware.admission import Admission, PeerFailures, RateLimit


class Clock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


def test_admission_caps_open_and_unauthenticated_connections():
    a = Admission(max_connections=4, max_unauthenticated=2)
    assert a.refusal(0, 0) is None and a.refusal(3, 1) is None
    assert "too many connections (4; at most 4)" in a.refusal(4, 0)
    assert "not authenticated (2; at most 2)" in a.refusal(2, 2)


def test_wrong_tokens_are_counted_per_address_across_connections_and_expire():
    clock = Clock()
    f = PeerFailures(max_failures=3, window_s=60.0, clock=clock)
    for _ in range(2):
        f.failed("10.0.0.9")
    assert f.blocked_for_s("10.0.0.9") == 0.0
    f.failed("10.0.0.9")
    assert f.blocked_for_s("10.0.0.9") == 60.0 and f.blocked_for_s("10.0.0.8") == 0.0
    clock.t += 45.0
    assert f.blocked_for_s("10.0.0.9") == 15.0
    clock.t += 15.1
    assert f.blocked_for_s("10.0.0.9") == 0.0  # the window has passed: its tokens are checked again


def test_the_rate_limit_allows_bursts_then_the_average_rate():
    clock = Clock()
    r = RateLimit(rate_hz=10.0, burst=5.0, clock=clock)
    assert [r.allow() for _ in range(7)] == [True] * 5 + [False] * 2
    clock.t += 0.31  # three tokens back (and a tenth)
    assert [r.allow() for _ in range(4)] == [True] * 3 + [False]
    clock.t += 100.0  # never more than the burst
    assert sum(r.allow() for _ in range(10)) == 5
