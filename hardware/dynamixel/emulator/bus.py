"""The emulated bus: instruction packets in, status packets out with their delivery times. No I/O.

Instructions: PING, READ, WRITE, REG_WRITE / ACTION, SYNC_WRITE, and in Protocol 2.0 SYNC_READ,
BULK_READ, BULK_WRITE, REBOOT, CLEAR. FACTORY_RESET is refused (an instruction error) unless the
chain allows it. A 1.0 broadcast PING gets no status packet (no 1.0 broadcast instruction does);
a 2.0 broadcast ping is answered by every servo. FAST_SYNC_READ / FAST_BULK_READ are answered as
unknown instructions (not on the e-manual's Protocol 2.0 page used here); the EX-106+ and RX
servos ignore BULK_READ, which they do not have.

Timing: replies wait for Return Delay Time; with ``emulate_wire_time`` they are also held back by
the time the instruction and the reply take on the wire at the line's baud rate.

Faults per servo (``inject``): drop replies, corrupt their checksum / CRC, send them late or cut
short, put noise before them, add error bits, or disappear from the bus altogether.
"""

from __future__ import annotations

import enum
import random
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass

from ..instructions import (
    parse_bulk_read, parse_bulk_write, parse_read, parse_sync_read, parse_sync_write, parse_write,
)
from ..errors import ParameterError
from ..models import get_model
from ..packets import (
    BROADCAST_ID, CorruptPacket, Instruction, InstructionPacket, P1ErrorBit, P2Error, PacketStream, Protocol,
    StatusPacket, to_le,
)
from .config import ChainConfig
from .errors import UnknownServoError
from .servo import EmulatedServo

__all__ = ["Fault", "FaultRule", "LoggedPacket", "BusStats", "BusEmulator"]


class Fault(str, enum.Enum):
    """What a servo can do wrong on the bus (see ``ServoChain.inject``)."""

    DROP_REPLY = "drop_reply"  # executes the instruction, its status packet is lost
    CORRUPT_CHECKSUM = "corrupt_checksum"  # status packet with a wrong checksum / CRC
    LATE_REPLY = "late_reply"  # status packet delayed by delay_s
    PARTIAL_REPLY = "partial_reply"  # only the first half of the status packet
    NOISE = "noise"  # garbage bytes on the line before the status packet
    ERROR_BIT = "error_bit"  # extra error bits in the status packet (nothing else changes)
    DISAPPEAR = "disappear"  # hears nothing, answers nothing (an unplugged servo)


@dataclass
class FaultRule:
    """One injected fault of one servo, until ``remaining`` replies have had it (None: until cleared)."""

    fault: Fault
    remaining: int | None  # None: until cleared
    probability: float
    delay_s: float
    error_bits: int
    noise: bytes


@dataclass(frozen=True)
class LoggedPacket:
    time_s: float  # time.monotonic() when the packet was complete
    seq: int
    packet: InstructionPacket | None  # None for a corrupt packet
    raw: bytes = b""


@dataclass(frozen=True)
class BusStats:
    packets: dict[str, int]  # valid instruction packets by instruction name
    corrupt_packets: int
    discarded_bytes: int
    resyncs: int
    replies_queued: int
    replies_delivered: int
    replies_dropped: int  # by DROP_REPLY or a full line buffer
    faults_applied: dict[str, int]
    ignored: dict[str, int]  # instructions not acted on, by reason
    bytes_in: int
    bytes_out: int


class BusEmulator:
    """Turns received bytes into status packets to send, with their delivery times. No I/O.

    ``receive(data, now_s)`` returns ``[(deliver_at_s, bytes)]`` on the ``time.monotonic()``
    scale; the physics uses ``clock`` (wall or manual). Not thread-safe: hold ``lock``.
    """

    def __init__(self, cfg: ChainConfig, clock=time.monotonic):
        self.cfg = cfg
        self.protocol = Protocol.of(cfg.protocol)
        self.clock = clock
        self.lock = threading.RLock()
        self._handler_map = self._handlers()
        self.reset()

    def reset(self) -> None:
        now = self.clock()
        self.line_baud = self.cfg.baud_rate  # what the controller set on the pty (the server updates it)
        self.rng = random.Random(self.cfg.seed)  # fault probabilities repeat after a reset
        self.servos = [EmulatedServo(get_model(s.model), s, self.cfg, now) for s in self.cfg.servos]
        self.stream = PacketStream(self.protocol, "instruction")
        self.seq = 0
        self.log: deque[LoggedPacket] = deque(maxlen=4096)
        self.packets: Counter[str] = Counter()
        self.ignored: Counter[str] = Counter()
        self.faults_applied: Counter[str] = Counter()
        self.resyncs = self.replies_queued = self.replies_delivered = self.replies_dropped = 0
        self.bytes_in = self.bytes_out = 0

    # -- lookup --------------------------------------------------------------------------------

    def servo(self, dxl_id: int) -> EmulatedServo:
        for s in self.servos:
            if s.id == dxl_id:
                return s
        raise UnknownServoError(dxl_id, tuple(s.id for s in self.servos))

    def _present(self, s: EmulatedServo) -> bool:
        """On the bus: hears the line's baud rate and has not disappeared (consumes DISAPPEAR)."""
        if not s.hears(self.line_baud):
            return False
        for rule in s.faults:
            if rule.fault is Fault.DISAPPEAR and self._fires(rule):
                self._consume(s, rule)
                return False
        return True

    def _targets(self, dxl_id: int) -> list[EmulatedServo]:
        if dxl_id == BROADCAST_ID:
            return sorted((s for s in self.servos if self._present(s)), key=lambda s: s.id)
        return [s for s in self.servos if s.id == dxl_id and self._present(s)]

    # -- input ---------------------------------------------------------------------------------

    def receive(self, data: bytes, now: float) -> list[tuple[float, bytes]]:
        self.bytes_in += len(data)
        out: list[tuple[float, bytes]] = []
        for item in self.stream.feed(data):
            out += self._handle(item, now)
        return out

    def resync(self, now: float) -> list[tuple[float, bytes]]:
        """The line went quiet with a partial packet buffered: drop it byte by byte (inter-byte timeout)."""
        out: list[tuple[float, bytes]] = []
        while self.stream.pending:
            self.resyncs += 1
            for item in self.stream.resync():
                out += self._handle(item, now)
        return out

    def _handle(self, item, now: float) -> list[tuple[float, bytes]]:
        self.seq += 1
        if isinstance(item, CorruptPacket):
            self.log.append(LoggedPacket(now, self.seq, None, item.raw))
            if item.id is None or item.id == BROADCAST_ID:
                return []
            # the addressed servo reports the checksum / CRC error
            replies = []
            for s in self._targets(item.id):
                if s.get("status_return_level") >= 2:
                    e = int(P1ErrorBit.CHECKSUM) if self.protocol is Protocol.V1 else int(P2Error.CRC)
                    replies.append((s, StatusPacket(self.protocol, s.id, s.status_error(e))))
            return self._schedule(replies, len(item.raw), now)
        pkt: InstructionPacket = item
        self.log.append(LoggedPacket(now, self.seq, pkt))
        self.packets[pkt.name] += 1
        handler = self._handler_map.get(pkt.instruction)
        if handler is None:
            return self._unsupported(pkt, now, "unknown instruction")
        try:
            replies = handler(pkt, self.clock())
        except ParameterError:
            self.ignored[f"malformed {pkt.name}"] += 1
            if pkt.is_broadcast:
                return []
            code = int(P1ErrorBit.INSTRUCTION) if self.protocol is Protocol.V1 else int(P2Error.INSTRUCTION)
            replies = [self._status(s, code) for s in self._targets(pkt.id) if s.replies_to(Instruction.WRITE)]
        return self._schedule(replies, self._wire_len(pkt), now)

    def _wire_len(self, pkt: InstructionPacket) -> int:
        """Bytes of the instruction on the wire (byte stuffing, rare, is not counted)."""
        return len(pkt.params) + (6 if self.protocol is Protocol.V1 else 10)

    def _handlers(self):
        common = {
            Instruction.PING: self._ping, Instruction.READ: self._read, Instruction.WRITE: self._write,
            Instruction.REG_WRITE: self._reg_write, Instruction.ACTION: self._action,
            Instruction.FACTORY_RESET: self._factory_reset, Instruction.SYNC_WRITE: self._sync_write,
            Instruction.BULK_READ: self._bulk_read,
        }
        if self.protocol is Protocol.V2:
            common.update({
                Instruction.REBOOT: self._reboot, Instruction.CLEAR: self._clear,
                Instruction.SYNC_READ: self._sync_read, Instruction.BULK_WRITE: self._bulk_write,
                Instruction.STATUS: self._status_seen,
            })
        return common

    def _status(self, s: EmulatedServo, error: int = 0, params: bytes = b"", dxl_id: int | None = None):
        return s, StatusPacket(self.protocol, s.id if dxl_id is None else dxl_id, s.status_error(error), params)

    def _unsupported(self, pkt: InstructionPacket, now: float, reason: str):
        self.ignored[f"{reason} {pkt.name}"] += 1
        if pkt.is_broadcast:
            return []
        code = int(P1ErrorBit.INSTRUCTION) if self.protocol is Protocol.V1 else int(P2Error.INSTRUCTION)
        replies = [self._status(s, code) for s in self._targets(pkt.id) if s.replies_to(Instruction.WRITE)]
        return self._schedule(replies, self._wire_len(pkt), now)

    # -- instructions (each returns [(servo, StatusPacket)] in the order they answer) ------------

    def _ping(self, pkt, t):
        if pkt.is_broadcast and self.protocol is Protocol.V1:
            return []  # 1.0: no Status Packet to the broadcast ID, PING included (e-manual, Status Return Level)
        replies = []  # 2.0 broadcast ping: every servo answers, in ID order
        for s in self._targets(pkt.id):
            s.update(t)
            params = b"" if self.protocol is Protocol.V1 else to_le(s.model.model_number, 2) + bytes(
                (s.model.firmware_version,))
            replies.append(self._status(s, 0, params))
        return replies

    def _read(self, pkt, t):
        if pkt.is_broadcast:
            self.ignored["broadcast READ"] += 1
            return []
        address, length = parse_read(self.protocol, pkt.params)
        replies = []
        for s in self._targets(pkt.id):
            err, data = s.read(address, length, t)
            if s.replies_to(pkt.instruction):
                replies.append(self._status(s, err, data))
        return replies

    def _write(self, pkt, t):
        address, data = parse_write(self.protocol, pkt.params)
        replies = []
        for s in self._targets(pkt.id):
            old_id = s.id
            err = s.write(address, data, t, self.seq)
            if not pkt.is_broadcast and s.replies_to(pkt.instruction):
                replies.append(self._status(s, err, dxl_id=old_id))  # a new ID answers under the old one
        return replies

    def _reg_write(self, pkt, t):
        address, data = parse_write(self.protocol, pkt.params, "REG_WRITE")
        replies = []
        for s in self._targets(pkt.id):
            err = s.write(address, data, t, dry_run=True)
            if not err:
                s.registered_write = (address, data)
                s.update(t)
            if not pkt.is_broadcast and s.replies_to(pkt.instruction):
                replies.append(self._status(s, err))
        return replies

    def _action(self, pkt, t):
        replies = []
        for s in self._targets(pkt.id):
            err = 0
            if s.registered_write is None:
                err = int(P1ErrorBit.INSTRUCTION) if self.protocol is Protocol.V1 else int(P2Error.INSTRUCTION)
            else:
                address, data = s.registered_write
                s.registered_write = None
                s.write(address, data, t, self.seq)
            if not pkt.is_broadcast and s.replies_to(pkt.instruction):
                replies.append(self._status(s, err))
        return replies

    def _factory_reset(self, pkt, t):
        option = pkt.params[0] if pkt.params else 0xFF
        targets = self._targets(pkt.id)
        if not self.cfg.allow_factory_reset or (pkt.is_broadcast and option == 0xFF and
                                                self.protocol is Protocol.V2):
            self.ignored["FACTORY_RESET refused"] += 1
            code = int(P1ErrorBit.INSTRUCTION) if self.protocol is Protocol.V1 else int(P2Error.RESULT_FAIL)
            return [self._status(s, code) for s in targets if not pkt.is_broadcast and s.replies_to(pkt.instruction)]
        replies = [self._status(s) for s in targets if not pkt.is_broadcast and s.replies_to(pkt.instruction)]
        for s in targets:
            s.factory_reset(t, option if self.protocol is Protocol.V2 else 0xFF)
        return replies

    def _reboot(self, pkt, t):
        targets = self._targets(pkt.id)
        replies = [self._status(s) for s in targets if not pkt.is_broadcast and s.replies_to(pkt.instruction)]
        for s in targets:
            s.reboot(t)
        return replies

    def _clear(self, pkt, t):
        replies = []
        for s in self._targets(pkt.id):
            s.update(t)
            err = int(P2Error.RESULT_FAIL) if s.get("moving") else 0  # only when stopped (e-manual)
            if not pkt.is_broadcast and s.replies_to(pkt.instruction):
                replies.append(self._status(s, err))
        return replies

    def _sync_write(self, pkt, t):
        if not pkt.is_broadcast:
            self.ignored["SYNC_WRITE not broadcast"] += 1
            return []
        address, _, blocks = parse_sync_write(self.protocol, pkt.params)
        present = {s.id: s for s in self._targets(BROADCAST_ID)}
        for dxl_id, data in blocks.items():
            if dxl_id in present:
                present[dxl_id].write(address, data, t, self.seq)
        return []

    def _sync_read(self, pkt, t):
        address, length, ids = parse_sync_read(pkt.params)
        present = {s.id: s for s in self._targets(BROADCAST_ID)}
        replies = []
        for dxl_id in dict.fromkeys(ids):
            s = present.get(dxl_id)
            if s is not None:
                err, data = s.read(address, length, t)
                if s.replies_to(pkt.instruction):
                    replies.append(self._status(s, err, data))
        return replies

    def _bulk_read(self, pkt, t):
        present = {s.id: s for s in self._targets(BROADCAST_ID)}
        if self.protocol is Protocol.V1 and not any(s.model.supports_bulk_read for s in present.values()):
            self.ignored["BULK_READ not supported by these models"] += 1
            return []
        replies, seen = [], set()
        for dxl_id, address, length in parse_bulk_read(self.protocol, pkt.params):
            s = present.get(dxl_id)
            if s is None or dxl_id in seen or not s.model.supports_bulk_read:
                continue
            seen.add(dxl_id)  # the same ID twice: only the first is processed
            err, data = s.read(address, length, t)
            if s.replies_to(pkt.instruction):
                replies.append(self._status(s, err, data))
        return replies

    def _bulk_write(self, pkt, t):
        present = {s.id: s for s in self._targets(BROADCAST_ID)}
        for dxl_id, address, data in parse_bulk_write(pkt.params):
            if dxl_id in present:
                present[dxl_id].write(address, data, t, self.seq)
        return []

    def _status_seen(self, pkt, t):
        return []  # another device's status packet on the line: servos ignore it

    # -- output: timing and faults -------------------------------------------------------------

    def _wire_s(self, nbytes: int) -> float:
        return nbytes * 10.0 / self.line_baud if self.cfg.emulate_wire_time else 0.0

    def _schedule(self, replies, instruction_len: int, now: float) -> list[tuple[float, bytes]]:
        """Delivery times: each servo waits its return delay after the instruction (and the
        preceding reply, as in SYNC_READ / BULK_READ); on the wire the bytes take their time."""
        out = []
        line_free = now + self._wire_s(instruction_len)
        for s, status in replies:
            start = max(line_free, now + self._wire_s(instruction_len) + s.return_delay_s)
            data = status.encode()
            done = start + self._wire_s(len(data))
            line_free = done
            self.replies_queued += 1
            sent = self._apply_faults(s, status, data, done)
            if sent is not None:
                out.append(sent)
        return out

    def _fires(self, rule: FaultRule) -> bool:
        return rule.probability >= 1.0 or self.rng.random() < rule.probability

    def _consume(self, s: EmulatedServo, rule: FaultRule) -> None:
        self.faults_applied[rule.fault.value] += 1
        if rule.remaining is not None:
            rule.remaining -= 1
            if rule.remaining <= 0:
                s.faults.remove(rule)

    def _apply_faults(self, s: EmulatedServo, status: StatusPacket, data: bytes, at: float):
        rules = [r for r in s.faults if r.fault is not Fault.DISAPPEAR]
        firing = [r for r in rules if self._fires(r)]
        for r in list(firing):
            self._consume(s, r)
        kinds = {r.fault for r in firing}
        for r in firing:
            if r.fault is Fault.ERROR_BIT:
                bits = r.error_bits & (0x7F if self.protocol is Protocol.V1 else 0xFF)
                data = StatusPacket(status.protocol, status.id, status.error | bits, status.params).encode()
        if Fault.DROP_REPLY in kinds:
            self.replies_dropped += 1
            return None
        if Fault.CORRUPT_CHECKSUM in kinds:
            data = data[:-1] + bytes(((data[-1] ^ 0x5A) or 0x01,))
        if Fault.PARTIAL_REPLY in kinds:
            data = data[:max(1, len(data) // 2)]
        for r in firing:
            if r.fault is Fault.NOISE:
                data = r.noise + data
            if r.fault is Fault.LATE_REPLY:
                at += r.delay_s
        return at, data

    # -- control (the chain calls these under ``lock``) ------------------------------------------

    def inject(self, dxl_id: int, fault: Fault | str, *, count: int | None = None, probability: float = 1.0,
               delay_s: float = 0.1, error_bits: int = 0, noise: bytes = b"\x00\x55\xaa\xff\x13") -> None:
        fault = Fault(fault)
        if count is not None and count < 1:
            raise ValueError(f"count must be >= 1 or None (until cleared), not {count}")
        if not 0.0 < probability <= 1.0:
            raise ValueError(f"probability must be in (0, 1], not {probability}")
        if fault is Fault.ERROR_BIT and not error_bits:
            raise ValueError("Fault.ERROR_BIT needs error_bits (e.g. P1ErrorBit.OVERLOAD)")
        self.servo(dxl_id).faults.append(FaultRule(fault, count, probability, float(delay_s), int(error_bits),
                                                    bytes(noise)))

    def clear_faults(self, dxl_id: int | None = None) -> None:
        for s in self.servos if dxl_id is None else [self.servo(dxl_id)]:
            s.faults.clear()

    def stats(self) -> BusStats:
        return BusStats(
            packets=dict(self.packets), corrupt_packets=self.stream.corrupt, discarded_bytes=self.stream.discarded,
            resyncs=self.resyncs, replies_queued=self.replies_queued, replies_delivered=self.replies_delivered,
            replies_dropped=self.replies_dropped, faults_applied=dict(self.faults_applied), ignored=dict(self.ignored),
            bytes_in=self.bytes_in, bytes_out=self.bytes_out,
        )
