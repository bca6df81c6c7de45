"""What builds an emulated chain: its servos and its settings (picklable: the emulator process
is sent them)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["ServoSpec", "ChainConfig"]


@dataclass(frozen=True)
class ServoSpec:
    """One servo of the chain. ``position_ticks``: power-on position (None: the center tick)."""

    id: int
    model: str = "EX-106+"
    position_ticks: int | None = None


@dataclass(frozen=True)
class ChainConfig:
    """Everything that builds a chain (picklable: it is sent to the emulator process)."""

    servos: tuple[ServoSpec, ...]
    protocol: int
    baud_rate: int = 1_000_000
    return_delay_us: int = 0
    emulate_wire_time: bool = False
    manual_clock: bool = False
    seed: int = 0
    temperature_c: float = 30.0
    voltage_v: float | None = None  # None: each model's datasheet voltage
    allow_factory_reset: bool = False
    inter_byte_timeout_s: float = 0.01
