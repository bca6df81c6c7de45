"""Errors of the Dynamixel wire protocol, shared by the packet codec and the emulated chain.

They keep their data as attributes and pickle across processes (the emulated chain can run in a
child process and send errors back).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ...kinematics.errors import GaitdeckError

if TYPE_CHECKING:
    from .packets import Protocol


class DynamixelError(GaitdeckError):
    """Base of the errors of the Dynamixel wire protocol and of the emulated servo chain."""

    def __reduce__(self):
        return (_restore_error, (type(self), self.args, dict(self.__dict__)))


def _restore_error(cls, args, state):
    e = cls.__new__(cls)
    Exception.__init__(e, *args)
    e.__dict__.update(state)
    return e


class PacketError(DynamixelError, ValueError):
    """Bytes that are not a valid packet. ``data`` holds the offending bytes."""

    def __init__(self, message: str, *, protocol: Protocol | None = None, data: bytes = b""):
        self.protocol = protocol
        self.data = bytes(data)
        shown = self.data[:32].hex(" ").upper() + (" ..." if len(self.data) > 32 else "")
        super().__init__(f"{message} [{shown}]" if self.data else message)


class HeaderError(PacketError):
    """The packet does not start with FF FF (1.0) or FF FF FD 00 (2.0)."""


class LengthError(PacketError):
    """The length field is impossible, or the bytes present do not match it."""


class ChecksumError(PacketError):
    """The checksum (1.0) or CRC-16 (2.0) does not match the packet."""

    def __init__(self, message: str, *, expected: int, received: int, protocol=None, data: bytes = b"",
                 packet_id: int | None = None):
        self.expected = expected
        self.received = received
        self.packet_id = packet_id
        super().__init__(message, protocol=protocol, data=data)


class IdError(PacketError):
    """A packet ID that the protocol does not allow (0xFF; 0xFD in 2.0)."""


class ParameterError(DynamixelError, ValueError):
    """The parameters of an instruction do not have the layout the instruction needs."""

    def __init__(self, instruction: str, reason: str, params: bytes = b""):
        self.instruction = instruction
        self.reason = reason
        self.params = bytes(params)
        super().__init__(f"{instruction}: {reason} (params {self.params.hex(' ').upper() or 'empty'})")


class EncodeError(DynamixelError, ValueError):
    """A packet cannot be built from these values (ID, byte range, length)."""
