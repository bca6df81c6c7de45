"""Waiting in tests: poll a condition with a deadline, and fail saying what was awaited."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def wait_until(predicate: Callable[[], T], timeout_s: float = 5.0, what: str = "condition", *,
               poll_s: float = 0.01, explain: Callable[[], str] | None = None) -> T:
    """Call ``predicate`` every ``poll_s`` until it returns a true value, and return that value.

    After ``timeout_s`` raise AssertionError naming ``what``, with what ``explain()`` says of the
    state then (the last status a server reported, say).
    """
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            detail = f"; {explain()}" if explain is not None else ""
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}{detail}")
        time.sleep(poll_s)
