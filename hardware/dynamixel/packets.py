"""Dynamixel Protocol 1.0 and 2.0 on the wire: packets, checksum, CRC-16, byte stuffing.

Everything here is pure bytes-in / bytes-out (no serial port, no threads), so the bridge, the
emulated servo chain and the tests share one encoder and one decoder. The parameter layouts of
the instructions are in :mod:`.instructions`, the errors in :mod:`.errors`.

Sources (the byte vectors of their examples are the unit tests' fixtures):

- Protocol 1.0: https://emanual.robotis.com/docs/en/dxl/protocol1/
  ``FF FF ID LEN INST PARAM... CHKSUM`` with ``LEN = params + 2`` and
  ``CHKSUM = ~(ID + LEN + INST + PARAM...) & 0xFF``. A status packet has the error byte where
  the instruction was.
- Protocol 2.0: https://emanual.robotis.com/docs/en/dxl/protocol2/
  ``FF FF FD 00 ID LEN_L LEN_H INST PARAM... CRC_L CRC_H`` with ``LEN = params + 3`` (a status
  packet has INST = 0x55 followed by an error byte). ``FF FF FD`` inside the instruction and
  parameter field is stuffed to ``FF FF FD FD``; the length and the CRC-16 (polynomial 0x8005,
  initial value 0, not reflected) are computed over the stuffed packet.

Multi-byte values are little endian in both protocols.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal, Union

from .errors import ChecksumError, EncodeError, HeaderError, IdError, LengthError, PacketError

__all__ = [
    "BROADCAST_ID", "P1_HEADER", "P2_HEADER", "P2_ALERT", "Protocol", "Instruction", "P1ErrorBit", "P2Error",
    "HardwareErrorBit", "InstructionPacket", "StatusPacket", "CorruptPacket", "Packet", "PacketStream",
    "checksum_p1", "crc16", "stuff", "unstuff", "decode_packet", "to_le", "from_le", "describe_error",
]

BROADCAST_ID = 0xFE
P1_HEADER = b"\xff\xff"
P2_HEADER = b"\xff\xff\xfd\x00"
P2_ALERT = 0x80  # bit 7 of a Protocol 2.0 status error byte: see Hardware Error Status
P2_STATUS = 0x55  # the instruction byte of every Protocol 2.0 status packet

# The official SDK's buffers (dynamixel_sdk 4.1.0): P1 TXPACKET_MAX_LEN 250, P2 1024 bytes.
P1_MAX_PACKET = 250
P2_MAX_PACKET = 1024


class Protocol(enum.IntEnum):
    V1 = 1
    V2 = 2

    @classmethod
    def of(cls, version: Protocol | int | float | str) -> Protocol:
        """Accept 1, 1.0, "1.0", 2, 2.0, ... (the SDK's PacketHandler takes floats)."""
        try:
            v = float(version)
        except (TypeError, ValueError):
            v = -1.0
        if v == 1.0:
            return cls.V1
        if v == 2.0:
            return cls.V2
        raise ValueError(f"unknown Dynamixel protocol {version!r}: known are 1.0 and 2.0")


class Instruction(enum.IntEnum):
    """Instruction codes (Protocol 1.0 uses the subset up to FACTORY_RESET, SYNC_WRITE, BULK_READ)."""

    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    REBOOT = 0x08  # 2.0
    CLEAR = 0x10  # 2.0
    STATUS = 0x55  # 2.0: the instruction byte of a status packet
    SYNC_READ = 0x82  # 2.0
    SYNC_WRITE = 0x83
    FAST_SYNC_READ = 0x8A  # 2.0 (SDK only; not in the e-manual page used here)
    BULK_READ = 0x92
    BULK_WRITE = 0x93  # 2.0
    FAST_BULK_READ = 0x9A  # 2.0 (SDK only)


class P1ErrorBit(enum.IntFlag):
    """Protocol 1.0 status error byte (e-manual, Protocol 1.0, Status Packet: Error)."""

    INPUT_VOLTAGE = 0x01
    ANGLE_LIMIT = 0x02
    OVERHEATING = 0x04
    RANGE = 0x08
    CHECKSUM = 0x10
    OVERLOAD = 0x20
    INSTRUCTION = 0x40


class P2Error(enum.IntEnum):
    """Protocol 2.0 error number: bits 0-6 of the status error byte (bit 7 is the alert)."""

    NONE = 0x00
    RESULT_FAIL = 0x01
    INSTRUCTION = 0x02
    CRC = 0x03
    DATA_RANGE = 0x04
    DATA_LENGTH = 0x05
    DATA_LIMIT = 0x06
    ACCESS = 0x07


class HardwareErrorBit(enum.IntFlag):
    """Hardware Error Status / Shutdown bits of X and MX(2.0) servos (e-manual, Shutdown)."""

    INPUT_VOLTAGE = 0x01
    OVERHEATING = 0x04
    MOTOR_ENCODER = 0x08
    ELECTRICAL_SHOCK = 0x10
    OVERLOAD = 0x20


def describe_error(protocol: Protocol | int, error: int) -> str:
    """Human words for a status error byte, e.g. ``'OVERLOAD|OVERHEATING'`` or ``'ACCESS, alert'``."""
    protocol = Protocol.of(protocol)
    if protocol is Protocol.V1:
        if not error:
            return "no error"
        names = [b.name for b in P1ErrorBit if error & b]
        unknown = error & ~sum(P1ErrorBit)
        if unknown:
            names.append(f"0x{unknown:02X}")
        return "|".join(names)
    number = error & 0x7F
    try:
        text = P2Error(number).name if number else "no error"
    except ValueError:
        text = f"unknown error 0x{number:02X}"
    return text + (", alert (check Hardware Error Status)" if error & P2_ALERT else "")


# ---------------------------------------------------------------------------------------------
# checksum, CRC, stuffing, integers


def checksum_p1(body: bytes | Iterable[int]) -> int:
    """Protocol 1.0 checksum of ID, LENGTH, INSTRUCTION/ERROR and parameters: ``~sum & 0xFF``."""
    return ~sum(body) & 0xFF


def _crc_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


CRC16_TABLE = _crc_table()  # CRC-16 with polynomial 0x8005 (the e-manual's CRC page / the SDK's table)


def crc16(data: bytes | Iterable[int], crc: int = 0) -> int:
    """Protocol 2.0 CRC-16 (polynomial 0x8005, MSB first, initial value 0), as the SDK's updateCRC."""
    table = CRC16_TABLE
    for b in data:
        crc = ((crc << 8) ^ table[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(field: bytes) -> bytes:
    """Byte-stuff the instruction + parameter field: after each ``FF FF FD`` insert one ``FD``."""
    out = bytearray()
    run = 0  # how many FF in a row ended the input so far (only the input counts, as in the SDK)
    for b in field:
        out.append(b)
        if b == 0xFD and run >= 2:
            out.append(0xFD)
        run = run + 1 if b == 0xFF else 0
    return bytes(out)


def unstuff(field: bytes) -> bytes:
    """Undo :func:`stuff`: ``FF FF FD FD`` becomes ``FF FF FD``."""
    out = bytearray()
    i, n = 0, len(field)
    while i < n:
        b = field[i]
        out.append(b)
        if b == 0xFD and i >= 2 and field[i - 1] == 0xFF and field[i - 2] == 0xFF and i + 1 < n \
                and field[i + 1] == 0xFD:
            i += 2  # skip the stuffed FD
            continue
        i += 1
    return bytes(out)


def to_le(value: int, size: int) -> bytes:
    """``value`` as ``size`` little-endian bytes; negative values in two's complement."""
    if size not in (1, 2, 4):
        raise EncodeError(f"register size must be 1, 2 or 4 bytes, not {size}")
    lo, hi = -(1 << (8 * size - 1)), (1 << (8 * size)) - 1
    if not lo <= value <= hi:
        raise EncodeError(f"value {value} does not fit in {size} byte(s) ({lo} .. {hi})")
    return (value & hi).to_bytes(size, "little")


def from_le(data: bytes, signed: bool = False) -> int:
    return int.from_bytes(bytes(data), "little", signed=signed)


# ---------------------------------------------------------------------------------------------
# packets


def _check_id(packet_id: int, protocol: Protocol) -> None:
    if not 0 <= packet_id <= 0xFE or (protocol is Protocol.V2 and packet_id == 0xFD):
        allowed = "0..253 or 254 (broadcast)" if protocol is Protocol.V1 else "0..252 or 254 (broadcast)"
        raise EncodeError(f"packet ID {packet_id} not allowed in protocol {protocol.value}.0: {allowed}")


def _encode(protocol: Protocol, packet_id: int, field: bytes) -> bytes:
    """Frame an instruction (or status) field: header, ID, length, field, checksum / CRC."""
    protocol = Protocol.of(protocol)
    _check_id(packet_id, protocol)
    if protocol is Protocol.V1:
        length = len(field) + 1  # field already holds INST/ERROR + params; + checksum
        if length > 0xFF or length + 3 > P1_MAX_PACKET:
            raise EncodeError(f"protocol 1.0 packet too long: {length + 3} bytes (max {P1_MAX_PACKET})")
        body = bytes((packet_id, length)) + field
        return P1_HEADER + body + bytes((checksum_p1(body),))
    stuffed = stuff(field)
    length = len(stuffed) + 2  # + CRC
    if length + 7 > P2_MAX_PACKET:
        raise EncodeError(f"protocol 2.0 packet too long: {length + 7} bytes (max {P2_MAX_PACKET})")
    head = P2_HEADER + bytes((packet_id, length & 0xFF, length >> 8)) + stuffed
    crc = crc16(head)
    return head + bytes((crc & 0xFF, crc >> 8))


def _check_byte(name: str, value: int) -> None:
    if not 0 <= value <= 0xFF:
        raise EncodeError(f"{name} must be a byte (0..255), not {value}")


@dataclass(frozen=True)
class InstructionPacket:
    """An instruction from the controller. ``params`` are unstuffed (the logical bytes)."""

    protocol: Protocol
    id: int
    instruction: int
    params: bytes = b""

    def encode(self) -> bytes:
        _check_byte("instruction", self.instruction)
        return _encode(self.protocol, self.id, bytes((self.instruction,)) + bytes(self.params))

    @property
    def name(self) -> str:
        try:
            return Instruction(self.instruction).name
        except ValueError:
            return f"0x{self.instruction:02X}"

    @property
    def is_broadcast(self) -> bool:
        return self.id == BROADCAST_ID


@dataclass(frozen=True)
class StatusPacket:
    """A servo's answer. ``error`` is the status error byte (1.0 bits, 2.0 alert + number)."""

    protocol: Protocol
    id: int
    error: int = 0
    params: bytes = b""

    def encode(self) -> bytes:
        _check_byte("error", self.error)
        if Protocol.of(self.protocol) is Protocol.V1:
            if self.error & 0x80:
                raise EncodeError("protocol 1.0 error byte has no bit 7 (the SDK rejects such packets)")
            return _encode(Protocol.V1, self.id, bytes((self.error,)) + bytes(self.params))
        return _encode(Protocol.V2, self.id, bytes((P2_STATUS, self.error)) + bytes(self.params))

    def describe_error(self) -> str:
        return describe_error(self.protocol, self.error)


@dataclass(frozen=True)
class CorruptPacket:
    """A packet-shaped run of bytes whose checksum / CRC failed (reported by :class:`PacketStream`).

    ``id`` is the ID byte as received (it may itself be corrupt); a servo with that ID answers
    with the checksum / CRC error, as the e-manual's error tables say.
    """

    error: PacketError
    raw: bytes
    id: int | None


Packet = Union[InstructionPacket, StatusPacket]
Kind = Literal["instruction", "status"]


def _make(protocol: Protocol, kind: Kind, packet_id: int, field: bytes, raw: bytes) -> Packet:
    if protocol is Protocol.V1:
        if kind == "status":
            return StatusPacket(protocol, packet_id, field[0], field[1:])
        return InstructionPacket(protocol, packet_id, field[0], field[1:])
    if kind == "status":
        if field[0] != P2_STATUS:
            raise PacketError(f"protocol 2.0 status packet must carry instruction 0x55, not 0x{field[0]:02X}",
                              protocol=protocol, data=raw)
        if len(field) < 2:
            raise LengthError("protocol 2.0 status packet without an error byte", protocol=protocol, data=raw)
        return StatusPacket(protocol, packet_id, field[1], field[2:])
    return InstructionPacket(protocol, packet_id, field[0], field[1:])


def decode_packet(data: bytes, protocol: Protocol | int | float, kind: Kind = "instruction") -> Packet:
    """Decode exactly one complete packet; raise a :class:`PacketError` subclass naming the fault.

    ``kind`` says how to read a Protocol 1.0 packet (byte 4 is the instruction or the error byte;
    the wire format does not tell).
    """
    protocol = Protocol.of(protocol)
    data = bytes(data)
    if protocol is Protocol.V1:
        if not data.startswith(P1_HEADER):
            raise HeaderError("protocol 1.0 packet must start with FF FF", protocol=protocol, data=data)
        if len(data) < 6:
            raise LengthError(f"protocol 1.0 packet needs at least 6 bytes, got {len(data)}", protocol=protocol,
                              data=data)
        packet_id, length = data[2], data[3]
        if packet_id == 0xFF:
            raise IdError("packet ID 0xFF is not allowed", protocol=protocol, data=data)
        if length < 2:
            raise LengthError(f"length field {length} < 2 (instruction/error + checksum)", protocol=protocol,
                              data=data)
        if len(data) != length + 4:
            raise LengthError(f"length field says {length + 4} bytes in all, got {len(data)}", protocol=protocol,
                              data=data)
        expected = checksum_p1(data[2:-1])
        if data[-1] != expected:
            raise ChecksumError(f"checksum 0x{data[-1]:02X} received, 0x{expected:02X} expected",
                                expected=expected, received=data[-1], protocol=protocol, data=data,
                                packet_id=packet_id)
        return _make(protocol, kind, packet_id, data[4:-1], data)
    if not data.startswith(P2_HEADER):
        raise HeaderError("protocol 2.0 packet must start with FF FF FD 00", protocol=protocol, data=data)
    if len(data) < 10:
        raise LengthError(f"protocol 2.0 packet needs at least 10 bytes, got {len(data)}", protocol=protocol,
                          data=data)
    packet_id = data[4]
    length = data[5] | data[6] << 8
    if packet_id in (0xFD, 0xFF):
        raise IdError(f"packet ID 0x{packet_id:02X} is not allowed (it would read as a header)",
                      protocol=protocol, data=data)
    if length < 3:
        raise LengthError(f"length field {length} < 3 (instruction + CRC)", protocol=protocol, data=data)
    if len(data) != length + 7:
        raise LengthError(f"length field says {length + 7} bytes in all, got {len(data)}", protocol=protocol,
                          data=data)
    expected = crc16(data[:-2])
    received = data[-2] | data[-1] << 8
    if received != expected:
        raise ChecksumError(f"CRC 0x{received:04X} received, 0x{expected:04X} expected", expected=expected,
                            received=received, protocol=protocol, data=data, packet_id=packet_id)
    return _make(protocol, kind, packet_id, unstuff(data[7:-2]), data)


class PacketStream:
    """Find packets in a byte stream that may hold garbage, split packets and corrupt packets.

    ``feed(data)`` returns the packets completed so far, in order, each an
    :class:`InstructionPacket` / :class:`StatusPacket`, or a :class:`CorruptPacket` for a framed
    packet whose checksum / CRC failed. It never raises on bad input: bytes that cannot start a
    packet are dropped and counted in ``discarded``.

    A partial packet waits in ``pending`` for the rest. A servo gives up on a partial packet when
    the line stays quiet (its inter-byte timeout): :meth:`resync` does that, dropping one byte and
    scanning again, so a length byte hit by noise cannot swallow the packets after it for good.
    """

    def __init__(self, protocol: Protocol | int | float, kind: Kind = "instruction", max_packet: int | None = None):
        self.protocol = Protocol.of(protocol)
        self.kind: Kind = kind
        self.max_packet = max_packet or (P1_MAX_PACKET if self.protocol is Protocol.V1 else P2_MAX_PACKET)
        self._buf = bytearray()
        self.discarded = 0  # garbage bytes dropped
        self.corrupt = 0  # framed packets with a bad checksum / CRC

    @property
    def pending(self) -> bytes:
        return bytes(self._buf)

    def feed(self, data: bytes) -> list[Packet | CorruptPacket]:
        self._buf += data
        return self._scan()

    def resync(self) -> list[Packet | CorruptPacket]:
        """Give up on the partial packet at the head of the buffer (drop one byte) and rescan."""
        if not self._buf:
            return []
        del self._buf[0]
        self.discarded += 1
        return self._scan()

    def _drop(self, n: int) -> None:
        del self._buf[:n]
        self.discarded += n

    def _scan(self) -> list[Packet | CorruptPacket]:
        out: list[Packet | CorruptPacket] = []
        header = P1_HEADER if self.protocol is Protocol.V1 else P2_HEADER
        while True:
            buf = self._buf
            at = buf.find(header)
            if at < 0:
                # keep a tail that may be the start of a header (FF, FF FF, FF FF FD)
                keep = 0
                for k in range(min(len(header) - 1, len(buf)), 0, -1):
                    if buf.endswith(header[:k]):
                        keep = k
                        break
                self._drop(len(buf) - keep)
                return out
            if at:
                self._drop(at)
            total = self._frame_length()
            if total is None:  # header seen, not enough bytes to know the length yet
                return out
            if total < 0:  # impossible ID / length: this header was noise
                self._drop(1)
                continue
            if len(self._buf) < total:
                return out
            raw = bytes(self._buf[:total])
            try:
                packet = decode_packet(raw, self.protocol, self.kind)
            except ChecksumError as e:
                del self._buf[:total]
                self.corrupt += 1
                out.append(CorruptPacket(e, raw, e.packet_id))
                continue
            except PacketError:
                # framed but not of the expected kind (e.g. a 1.0 status error byte > 0x7F): noise
                self._drop(1)
                continue
            if self.kind == "status" and self.protocol is Protocol.V1 and packet.error > 0x7F:
                self._drop(1)
                continue
            del self._buf[:total]
            out.append(packet)

    def _frame_length(self) -> int | None:
        """Total packet length from the header at buf[0]; None if unknown yet, -1 if impossible."""
        buf = self._buf
        if self.protocol is Protocol.V1:
            if len(buf) < 4:
                return None
            if buf[2] == 0xFF or buf[3] < 2 or buf[3] + 4 > self.max_packet:
                return -1
            return buf[3] + 4
        if len(buf) < 7:
            return None
        length = buf[5] | buf[6] << 8
        minimum = 4 if self.kind == "status" else 3
        if buf[4] in (0xFD, 0xFF) or length < minimum or length + 7 > self.max_packet:
            return -1
        return length + 7
