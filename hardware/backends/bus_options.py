"""The tuning of one Dynamixel bus (:class:`BusOptions`), checked once where it is built."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

from .base import BackendError

__all__ = ["BusOptions"]


@dataclass(frozen=True)
class BusOptions:
    """How :class:`~gaitdeck.hardware.backends.dynamixel.DynamixelBackend` drives its bus.

    baud, protocol: override the servo map's bus defaults (None: the map's).
    bus_budget_s: wire time per tick for the sync write and the reads [s].
    current_every: read the current every this many rounds of the read rotation (0: never).
    miss_limit: consecutive missing / corrupt replies (and pair mismatches) that make a fault.
    no_reply_after_s: ... and only once the servo has not answered for this long [s].
    retry_interval_s: how often a servo in ``no_reply`` is polled [s].
    pair_tolerance_rad: largest disagreement of a pair at the joint [rad].
    reply_timeout_ms: wait for a reply [ms]; None: from the adapter's latency timer.
    step_time_limit_s: no further reads in a tick once ``step`` has taken this long [s] (USB
        adapters add latency per transaction; a loaded host delays the pty); None: the budget only.
    settle_tolerance_rad: how close to the stand pose ``open`` waits for, at the servo [rad].
    open_timeout_s: longest wait for the stand pose in ``open`` [s]; None: from the distance.
    """

    baud: int | None = None
    protocol: int | None = None
    bus_budget_s: float = 2.5e-3
    current_every: int = 1
    miss_limit: int = 3
    no_reply_after_s: float = 0.2
    retry_interval_s: float = 0.5
    pair_tolerance_rad: float = math.radians(3.0)
    reply_timeout_ms: float | None = None
    step_time_limit_s: float | None = 4e-3
    settle_tolerance_rad: float = math.radians(2.0)
    open_timeout_s: float | None = None

    def __post_init__(self):
        for key, ok in (("bus_budget_s", self.bus_budget_s > 0),
                        ("current_every", self.current_every >= 0),
                        ("miss_limit", self.miss_limit >= 1),
                        ("no_reply_after_s", self.no_reply_after_s >= 0),
                        ("retry_interval_s", self.retry_interval_s >= 0),
                        ("pair_tolerance_rad", self.pair_tolerance_rad > 0),
                        ("reply_timeout_ms", self.reply_timeout_ms is None or self.reply_timeout_ms > 0),
                        ("step_time_limit_s", self.step_time_limit_s is None or self.step_time_limit_s > 0),
                        ("settle_tolerance_rad", self.settle_tolerance_rad > 0),
                        ("open_timeout_s", self.open_timeout_s is None or self.open_timeout_s > 0)):
            if not ok:
                raise BackendError(f"{key}: {getattr(self, key)!r} is out of range")

    @classmethod
    def of(cls, options: Mapping[str, object] | None = None, **overrides) -> BusOptions:
        """Options from keywords (a CLI's or a caller's), an unknown name refused by name."""
        given = {**(options or {}), **overrides}
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(given) - known)
        if unknown:
            raise BackendError(f"{unknown[0]}: not a bus option; the options are {', '.join(sorted(known))}")
        return cls(**given)
