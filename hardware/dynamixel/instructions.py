"""Instruction parameters of Dynamixel Protocol 1.0 and 2.0: the layouts of the e-manual's
Instruction Details (READ, WRITE, SYNC / BULK READ and WRITE), built and parsed.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from .errors import EncodeError, ParameterError
from .packets import Protocol, from_le, to_le


def _addr_len(protocol: Protocol) -> int:
    return 1 if Protocol.of(protocol) is Protocol.V1 else 2


def read_params(protocol, address: int, length: int) -> bytes:
    n = _addr_len(protocol)
    return to_le(address, n) + to_le(length, n)


def parse_read(protocol, params: bytes) -> tuple[int, int]:
    """READ parameters -> (address, length)."""
    n = _addr_len(protocol)
    if len(params) != 2 * n:
        raise ParameterError("READ", f"needs {2 * n} parameter bytes (address, length), got {len(params)}",
                             params)
    return from_le(params[:n]), from_le(params[n:])


def write_params(protocol, address: int, data: bytes) -> bytes:
    return to_le(address, _addr_len(protocol)) + bytes(data)


def parse_write(protocol, params: bytes, instruction: str = "WRITE") -> tuple[int, bytes]:
    """WRITE / REG_WRITE parameters -> (address, data)."""
    n = _addr_len(protocol)
    if len(params) < n + 1:
        raise ParameterError(instruction, f"needs an address ({n} byte(s)) and at least one data byte", params)
    return from_le(params[:n]), bytes(params[n:])


def sync_write_params(protocol, address: int, length: int, data_by_id: Mapping[int, bytes]) -> bytes:
    n = _addr_len(protocol)
    out = bytearray(to_le(address, n) + to_le(length, n))
    for dxl_id, data in data_by_id.items():
        if len(data) != length:
            raise EncodeError(f"SYNC_WRITE data for ID {dxl_id} has {len(data)} bytes, not {length}")
        out.append(dxl_id)
        out += bytes(data)
    return bytes(out)


def parse_sync_write(protocol, params: bytes) -> tuple[int, int, dict[int, bytes]]:
    """SYNC_WRITE parameters -> (address, length, {id: data}) in packet order."""
    n = _addr_len(protocol)
    if len(params) < 2 * n:
        raise ParameterError("SYNC_WRITE", f"needs address and length ({2 * n} bytes)", params)
    address, length = from_le(params[:n]), from_le(params[n:2 * n])
    body = params[2 * n:]
    if length == 0 or len(body) % (length + 1):
        raise ParameterError("SYNC_WRITE", f"{len(body)} data bytes are not a whole number of "
                             f"(ID + {length}-byte) blocks", params)
    blocks = {}
    for i in range(0, len(body), length + 1):
        blocks.setdefault(body[i], bytes(body[i + 1:i + 1 + length]))  # first block of an ID wins
    return address, length, blocks


def sync_read_params(address: int, length: int, ids: Iterable[int]) -> bytes:
    return to_le(address, 2) + to_le(length, 2) + bytes(ids)


def parse_sync_read(params: bytes) -> tuple[int, int, list[int]]:
    """2.0 SYNC_READ parameters -> (address, length, ids)."""
    if len(params) < 5:
        raise ParameterError("SYNC_READ", "needs address (2), length (2) and at least one ID", params)
    return from_le(params[:2]), from_le(params[2:4]), list(params[4:])


def bulk_read_params(protocol, requests: Iterable[tuple[int, int, int]]) -> bytes:
    """BULK_READ parameters from (id, address, length) triples (1.0 starts with a 0x00 byte)."""
    if Protocol.of(protocol) is Protocol.V1:
        out = bytearray(b"\x00")
        for dxl_id, address, length in requests:
            out += bytes((length, dxl_id, address))
        return bytes(out)
    out = bytearray()
    for dxl_id, address, length in requests:
        out += bytes((dxl_id,)) + to_le(address, 2) + to_le(length, 2)
    return bytes(out)


def parse_bulk_read(protocol, params: bytes) -> list[tuple[int, int, int]]:
    """BULK_READ parameters -> [(id, address, length)] in packet order."""
    if Protocol.of(protocol) is Protocol.V1:
        if len(params) < 4 or params[0] != 0 or (len(params) - 1) % 3:
            raise ParameterError("BULK_READ", "1.0 layout is 0x00 then (length, ID, address) triples", params)
        return [(params[i + 1], params[i + 2], params[i]) for i in range(1, len(params), 3)]
    if not params or len(params) % 5:
        raise ParameterError("BULK_READ", "2.0 layout is (ID, address (2), length (2)) blocks", params)
    return [(params[i], from_le(params[i + 1:i + 3]), from_le(params[i + 3:i + 5])) for i in range(0, len(params), 5)]


def bulk_write_params(blocks: Iterable[tuple[int, int, bytes]]) -> bytes:
    out = bytearray()
    for dxl_id, address, data in blocks:
        out += bytes((dxl_id,)) + to_le(address, 2) + to_le(len(data), 2) + bytes(data)
    return bytes(out)


def parse_bulk_write(params: bytes) -> list[tuple[int, int, bytes]]:
    """2.0 BULK_WRITE parameters -> [(id, address, data)]."""
    out, i = [], 0
    while i < len(params):
        if i + 5 > len(params):
            raise ParameterError("BULK_WRITE", f"block at byte {i} is cut short", params)
        dxl_id, address, length = params[i], from_le(params[i + 1:i + 3]), from_le(params[i + 3:i + 5])
        data = params[i + 5:i + 5 + length]
        if length == 0 or len(data) != length:
            raise ParameterError("BULK_WRITE", f"block for ID {dxl_id} announces {length} bytes, has {len(data)}",
                                 params)
        out.append((dxl_id, address, bytes(data)))
        i += 5 + length
    if not out:
        raise ParameterError("BULK_WRITE", "no blocks", params)
    return out
