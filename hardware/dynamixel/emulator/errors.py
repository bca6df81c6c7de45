"""Errors of the emulated servo chain."""

from __future__ import annotations

from ..errors import DynamixelError

__all__ = ["ServoSimError", "UnknownServoError", "ChainStateError", "ChainConfigError"]


class ServoSimError(DynamixelError):
    """Base of the emulated chain's errors."""


class UnknownServoError(ServoSimError, KeyError):
    def __init__(self, dxl_id: int, known: tuple[int, ...]):
        self.dxl_id = dxl_id
        self.known = known
        super().__init__(dxl_id, known)

    def __str__(self) -> str:
        return f"no servo with ID {self.dxl_id} on the emulated chain; IDs: {list(self.known)}"


class ChainStateError(ServoSimError, RuntimeError):
    """The chain is not running, or its emulator process stopped answering."""


class ChainConfigError(ServoSimError, ValueError):
    """An impossible chain: duplicate IDs, mixed protocols, a baud rate a model cannot do..."""
