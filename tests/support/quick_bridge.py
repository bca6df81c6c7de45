"""A bridge for protocol tests: the ideal backend on real time, quick ramps, no entry sway."""

from __future__ import annotations

from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware.bridge import Bridge
from gaitdeck.hardware.engine import EngineConfig

from .ideal_backend import IdealBackend

#: half-cycle ramps and no entry: a start walks the set within a cycle
QUICK = EngineConfig(ramp_cycles=0.5, stand_ramp_cycles=0.5, entry_cycles=0.0)


def quick_bridge(profile, token: str, cls: type[Bridge] = Bridge, port: int = 0) -> Bridge:
    """An unstarted bridge (``cls``, a Bridge or a subclass) holding march_in_place."""
    backend = IdealBackend()
    backend.simulated_time = False  # a real-time robot as far as the bridge knows
    return cls(backend, profile, token, get_preset("march_in_place"), port=port, engine_config=QUICK)
