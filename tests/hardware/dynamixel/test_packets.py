"""Dynamixel packets and instruction parameters (hardware/dynamixel/packets.py, instructions.py).

(a) The e-manual's example packets, byte for byte (Protocol 1.0 and 2.0 pages: PING, READ,
WRITE, REG_WRITE, ACTION, FACTORY_RESET, REBOOT, CLEAR, SYNC_READ/WRITE, BULK_READ/WRITE);
(b) the official SDK as the reference encoder: what dynamixel_sdk would put on the wire for the
same instruction, captured with a stand-in port, equals ours (property tests, including data
that needs byte stuffing); (c) the stream parser against garbage, split and corrupt packets.
"""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dynamixel_sdk as sdk
from gaitdeck.hardware.dynamixel.errors import (
    ChecksumError, EncodeError, HeaderError, IdError, LengthError, PacketError, ParameterError,
)
from gaitdeck.hardware.dynamixel.instructions import (
    bulk_read_params, bulk_write_params, parse_bulk_read, parse_bulk_write, parse_read, parse_sync_read,
    parse_sync_write, parse_write, read_params, sync_read_params, sync_write_params, write_params,
)
from gaitdeck.hardware.dynamixel.packets import (
    BROADCAST_ID, CorruptPacket, Instruction, InstructionPacket, P1ErrorBit, P2Error, PacketStream, Protocol,
    StatusPacket, checksum_p1, crc16, decode_packet, describe_error, from_le, stuff, to_le, unstuff,
)

V1, V2 = Protocol.V1, Protocol.V2


def b(text: str) -> bytes:
    return bytes.fromhex(text)


# ---------------------------------------------------------------------------------------------
# (a) the e-manual's examples

# (protocol, hex bytes, expected packet); from emanual.robotis.com/docs/en/dxl/protocol1/ and /protocol2/
MANUAL_INSTRUCTIONS = [
    # Protocol 1.0
    ("checksum example", V1, "FF FF 01 05 03 0C 64 AA DC", InstructionPacket(V1, 1, 0x03, b("0C 64 AA"))),
    ("ping", V1, "FF FF 01 02 01 FB", InstructionPacket(V1, 1, Instruction.PING)),
    ("read temperature", V1, "FF FF 01 04 02 2B 01 CC", InstructionPacket(V1, 1, Instruction.READ, b("2B 01"))),
    ("write ID broadcast", V1, "FF FF FE 04 03 03 01 F6",
     InstructionPacket(V1, BROADCAST_ID, Instruction.WRITE, b("03 01"))),
    ("reg write", V1, "FF FF 01 05 04 1E F4 01 E2", InstructionPacket(V1, 1, Instruction.REG_WRITE, b("1E F4 01"))),
    ("action", V1, "FF FF FE 02 05 FA", InstructionPacket(V1, BROADCAST_ID, Instruction.ACTION)),
    ("factory reset", V1, "FF FF 00 02 06 F7", InstructionPacket(V1, 0, Instruction.FACTORY_RESET)),
    ("sync write", V1, "FF FF FE 0E 83 1E 04 00 10 00 50 01 01 20 02 60 03 67",
     InstructionPacket(V1, BROADCAST_ID, Instruction.SYNC_WRITE, b("1E 04 00 10 00 50 01 01 20 02 60 03"))),
    ("bulk read", V1, "FF FF FE 09 92 00 02 01 1E 02 02 24 1D",
     InstructionPacket(V1, BROADCAST_ID, Instruction.BULK_READ, b("00 02 01 1E 02 02 24"))),
    # Protocol 2.0
    ("ping", V2, "FF FF FD 00 01 03 00 01 19 4E", InstructionPacket(V2, 1, Instruction.PING)),
    ("broadcast ping", V2, "FF FF FD 00 FE 03 00 01 31 42", InstructionPacket(V2, BROADCAST_ID, Instruction.PING)),
    ("read", V2, "FF FF FD 00 01 07 00 02 84 00 04 00 1D 15", InstructionPacket(V2, 1, Instruction.READ,
                                                                                b("84 00 04 00"))),
    ("write", V2, "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89",
     InstructionPacket(V2, 1, Instruction.WRITE, b("74 00 00 02 00 00"))),
    ("reg write", V2, "FF FF FD 00 01 09 00 04 68 00 C8 00 00 00 AE 8E",
     InstructionPacket(V2, 1, Instruction.REG_WRITE, b("68 00 C8 00 00 00"))),
    ("action", V2, "FF FF FD 00 01 03 00 05 02 CE", InstructionPacket(V2, 1, Instruction.ACTION)),
    ("factory reset", V2, "FF FF FD 00 01 04 00 06 01 A1 E6", InstructionPacket(V2, 1, Instruction.FACTORY_RESET,
                                                                               b("01"))),
    ("reboot", V2, "FF FF FD 00 01 03 00 08 2F 4E", InstructionPacket(V2, 1, Instruction.REBOOT)),
    ("clear", V2, "FF FF FD 00 01 08 00 10 01 44 58 4C 22 B1 DC",
     InstructionPacket(V2, 1, Instruction.CLEAR, b("01 44 58 4C 22"))),
    ("sync read", V2, "FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA",
     InstructionPacket(V2, BROADCAST_ID, Instruction.SYNC_READ, b("84 00 04 00 01 02"))),
    ("sync write", V2, "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87",
     InstructionPacket(V2, BROADCAST_ID, Instruction.SYNC_WRITE, b("74 00 04 00 01 96 00 00 00 02 AA 00 00 00"))),
    ("bulk read", V2, "FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05",
     InstructionPacket(V2, BROADCAST_ID, Instruction.BULK_READ, b("01 90 00 02 00 02 92 00 01 00"))),
    ("bulk write", V2, "FF FF FD 00 FE 10 00 93 01 20 00 02 00 A0 00 02 1F 00 01 00 50 B7 68",
     InstructionPacket(V2, BROADCAST_ID, Instruction.BULK_WRITE, b("01 20 00 02 00 A0 00 02 1F 00 01 00 50"))),
]

MANUAL_STATUSES = [
    ("ping reply", V1, "FF FF 01 02 00 FC", StatusPacket(V1, 1, 0)),
    ("read reply", V1, "FF FF 01 03 00 20 DB", StatusPacket(V1, 1, 0, b("20"))),
    ("error example", V1, "FF FF 01 02 24 D8", StatusPacket(V1, 1, 0x24)),
    ("factory reset reply", V1, "FF FF 00 02 00 FD", StatusPacket(V1, 0, 0)),
    ("bulk read ID 1", V1, "FF FF 01 04 00 00 80 7A", StatusPacket(V1, 1, 0, b("00 80"))),
    ("bulk read ID 2", V1, "FF FF 02 04 00 00 80 79", StatusPacket(V1, 2, 0, b("00 80"))),
    ("ping reply", V2, "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D", StatusPacket(V2, 1, 0, b("06 04 26"))),
    ("ping reply ID 2", V2, "FF FF FD 00 02 07 00 55 00 06 04 26 6F 6D", StatusPacket(V2, 2, 0, b("06 04 26"))),
    ("read reply", V2, "FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0", StatusPacket(V2, 1, 0, b("A6 00 00 00"))),
    ("write reply", V2, "FF FF FD 00 01 04 00 55 00 A1 0C", StatusPacket(V2, 1, 0)),
    ("sync read ID 2", V2, "FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE", StatusPacket(V2, 2, 0, b("1F 08 00 00"))),
    ("bulk read ID 1", V2, "FF FF FD 00 01 06 00 55 00 77 00 C3 69", StatusPacket(V2, 1, 0, b("77 00"))),
    ("bulk read ID 2", V2, "FF FF FD 00 02 05 00 55 00 24 8B A9", StatusPacket(V2, 2, 0, b("24"))),
]


@pytest.mark.parametrize("what,protocol,wire,packet", MANUAL_INSTRUCTIONS,
                         ids=[f"{p.value}.0-{w}" for w, p, _, _ in MANUAL_INSTRUCTIONS])
def test_manual_instruction_packets(what, protocol, wire, packet):
    assert packet.encode() == b(wire)
    assert decode_packet(b(wire), protocol, "instruction") == packet


@pytest.mark.parametrize("what,protocol,wire,packet", MANUAL_STATUSES,
                         ids=[f"{p.value}.0-{w}" for w, p, _, _ in MANUAL_STATUSES])
def test_manual_status_packets(what, protocol, wire, packet):
    assert packet.encode() == b(wire)
    assert decode_packet(b(wire), protocol, "status") == packet


def test_manual_parameter_layouts():
    # Protocol 1.0 sync write: ID 0 goal 0x010 speed 0x150, ID 1 goal 0x220 speed 0x360
    params = sync_write_params(V1, 30, 4, {0: b("10 00 50 01"), 1: b("20 02 60 03")})
    assert params == b("1E 04 00 10 00 50 01 01 20 02 60 03")
    assert parse_sync_write(V1, params) == (30, 4, {0: b("10 00 50 01"), 1: b("20 02 60 03")})
    assert bulk_read_params(V1, [(1, 30, 2), (2, 36, 2)]) == b("00 02 01 1E 02 02 24")
    assert parse_bulk_read(V1, b("00 02 01 1E 02 02 24")) == [(1, 30, 2), (2, 36, 2)]
    # Protocol 2.0
    assert read_params(V2, 132, 4) == b("84 00 04 00")
    assert write_params(V2, 116, to_le(512, 4)) == b("74 00 00 02 00 00")
    assert sync_read_params(132, 4, [1, 2]) == b("84 00 04 00 01 02")
    assert parse_sync_read(b("84 00 04 00 01 02")) == (132, 4, [1, 2])
    sw = sync_write_params(V2, 116, 4, {1: to_le(150, 4), 2: to_le(170, 4)})
    assert sw == b("74 00 04 00 01 96 00 00 00 02 AA 00 00 00")
    assert bulk_read_params(V2, [(1, 144, 2), (2, 146, 1)]) == b("01 90 00 02 00 02 92 00 01 00")
    assert parse_bulk_read(V2, b("01 90 00 02 00 02 92 00 01 00")) == [(1, 144, 2), (2, 146, 1)]
    bw = bulk_write_params([(1, 32, to_le(160, 2)), (2, 31, b("50"))])
    assert bw == b("01 20 00 02 00 A0 00 02 1F 00 01 00 50")
    assert parse_bulk_write(bw) == [(1, 32, b("A0 00")), (2, 31, b("50"))]


def test_error_bytes_are_named():
    assert P1ErrorBit(0x24) == P1ErrorBit.OVERLOAD | P1ErrorBit.OVERHEATING  # the manual's example
    assert describe_error(V1, 0x24) == "OVERHEATING|OVERLOAD"
    assert describe_error(V1, 0) == "no error"
    assert describe_error(V2, 0x87) == "ACCESS, alert (check Hardware Error Status)"
    assert describe_error(V2, P2Error.CRC) == "CRC"


def test_checksum_and_crc_primitives():
    assert checksum_p1(b("01 05 03 0C 64 AA")) == 0xDC  # the manual's worked example
    assert crc16(b("FF FF FD 00 01 03 00 01")) == 0x4E19
    assert crc16(b"") == 0
    # incremental use: crc over two halves == crc over the whole
    data = b("FF FF FD 00 FE 09 00 82 84 00 04 00 01 02")
    assert crc16(data[7:], crc16(data[:7])) == crc16(data)


# ---------------------------------------------------------------------------------------------
# (b) the official SDK as reference


class CapturePort:
    """Stands in for dynamixel_sdk.PortHandler: keeps what the SDK writes, never receives."""

    def __init__(self):
        self.is_using = False
        self.sent: list[bytes] = []

    def clearPort(self):
        pass

    def writePort(self, packet):
        self.sent.append(bytes(packet))
        return len(packet)

    def setPacketTimeout(self, length):
        pass

    def getBaudRate(self):
        return 1_000_000


def test_crc_table_is_the_sdks():
    from gaitdeck.hardware.dynamixel.packets import CRC16_TABLE

    ph = sdk.PacketHandler(2.0)
    for i in range(256):
        assert ph.updateCRC(0, [i], 1) == crc16([i])
    assert all(ph.updateCRC(0, [i, 0], 2) == crc16([i, 0]) for i in range(256))
    assert len(CRC16_TABLE) == 256


# bytes biased toward the ones that matter for framing and stuffing
framing_bytes = st.one_of(st.sampled_from([0xFF, 0xFD, 0x00, 0x55]), st.integers(0, 255))


@settings(max_examples=200, deadline=None)
@given(data=st.lists(framing_bytes, max_size=64), seed=st.lists(framing_bytes, max_size=64))
def test_crc_matches_sdk(data, seed):
    ph = sdk.PacketHandler(2.0)
    start = crc16(seed)
    assert crc16(data, start) == ph.updateCRC(start, data, len(data))


@settings(max_examples=200, deadline=None)
@given(dxl_id=st.integers(0, 253), address=st.integers(0, 255), data=st.lists(framing_bytes, min_size=1, max_size=40))
def test_p1_write_and_read_match_sdk(dxl_id, address, data):
    ph, port = sdk.PacketHandler(1.0), CapturePort()
    ph.writeTxOnly(port, dxl_id, address, len(data), list(data))
    ph.regWriteTxOnly(port, dxl_id, address, len(data), list(data))
    ph.readTx(port, min(dxl_id, 253), address, len(data))
    write = InstructionPacket(V1, dxl_id, Instruction.WRITE, write_params(V1, address, bytes(data)))
    assert port.sent[0] == write.encode()
    assert port.sent[1] == InstructionPacket(V1, dxl_id, Instruction.REG_WRITE,
                                             write_params(V1, address, bytes(data))).encode()
    assert port.sent[2] == InstructionPacket(V1, dxl_id, Instruction.READ, read_params(V1, address, len(data))).encode()
    assert decode_packet(port.sent[0], V1) == InstructionPacket(V1, dxl_id, Instruction.WRITE,
                                                                 bytes([address]) + bytes(data))


def _unstuffed_p2(packet_id: int, field: bytes) -> bytes:
    """A 2.0 packet framed without byte stuffing (what dynamixel-sdk 4.1.0 sends, see below)."""
    length = len(field) + 2
    head = b("FF FF FD 00") + bytes((packet_id, length & 0xFF, length >> 8)) + field
    crc = crc16(head)
    return head + bytes((crc & 0xFF, crc >> 8))


@settings(max_examples=300, deadline=None)
@given(dxl_id=st.integers(0, 252), address=st.integers(0, 0xFFFF),
       data=st.lists(framing_bytes, min_size=1, max_size=60))
def test_p2_write_matches_sdk(dxl_id, address, data):
    ph, port = sdk.PacketHandler(2.0), CapturePort()
    ph.writeTxOnly(port, dxl_id, address, len(data), list(data))
    ours = InstructionPacket(V2, dxl_id, Instruction.WRITE, write_params(V2, address, bytes(data)))
    field = bytes((Instruction.WRITE,)) + ours.params
    if stuff(field) == field:
        assert port.sent[0] == ours.encode()
    else:
        # the SDK does not stuff (see test_sdk_protocol2_sends_without_byte_stuffing)
        assert port.sent[0] == _unstuffed_p2(dxl_id, field)
    if b"\xff\xff\xfd\xfd" not in field:
        assert decode_packet(port.sent[0], V2) == ours  # read right, stuffed or not, as a servo would


def test_sdk_protocol2_sends_without_byte_stuffing():
    """dynamixel-sdk 4.1.0: Protocol2PacketHandler.txPacket calls addStuffing and drops its result,
    so FF FF FD in the data goes out unstuffed (length and CRC of the unstuffed packet). A servo,
    and our decoder, still read it right, unless the data holds FF FF FD FD (then one FD is
    removed as stuffing). Our encoder stuffs, as the e-manual says; replies are stuffed and the
    SDK's receive side unstuffs them."""
    ph, port = sdk.PacketHandler(2.0), CapturePort()
    ph.writeTxOnly(port, 1, 20, 4, [0xFF, 0xFF, 0xFD, 0x00])
    assert port.sent[0] == b("FF FF FD 00 01 09 00 03 14 00 FF FF FD 00 AF 07")
    assert InstructionPacket(V2, 1, Instruction.WRITE, b("14 00 FF FF FD 00")).encode() == \
        b("FF FF FD 00 01 0A 00 03 14 00 FF FF FD FD 00 21 81")
    assert decode_packet(port.sent[0], V2).params == b("14 00 FF FF FD 00")


@settings(max_examples=100, deadline=None)
@given(blocks=st.dictionaries(st.integers(0, 252), st.lists(framing_bytes, min_size=4, max_size=4), min_size=1,
                              max_size=18), address=st.integers(0, 0x3FF), protocol=st.sampled_from([V1, V2]))
def test_group_sync_write_matches_sdk(blocks, address, protocol):
    ph, port = sdk.PacketHandler(float(protocol)), CapturePort()
    if protocol is V1:
        address &= 0xFF
    group = sdk.GroupSyncWrite(port, ph, address, 4)
    for dxl_id, data in blocks.items():
        assert group.addParam(dxl_id, list(data))
    assert group.txPacket() == sdk.COMM_SUCCESS
    params = sync_write_params(protocol, address, 4, {i: bytes(d) for i, d in blocks.items()})
    field = bytes((Instruction.SYNC_WRITE,)) + params
    if protocol is V1 or stuff(field) == field:
        assert port.sent[0] == InstructionPacket(protocol, BROADCAST_ID, Instruction.SYNC_WRITE, params).encode()
    else:
        assert port.sent[0] == _unstuffed_p2(BROADCAST_ID, field)  # the SDK does not stuff
    if b"\xff\xff\xfd\xfd" not in field:
        assert parse_sync_write(protocol, decode_packet(port.sent[0], protocol).params)[2] == {
            i: bytes(d) for i, d in blocks.items()}


@settings(max_examples=100, deadline=None)
@given(requests=st.dictionaries(st.integers(0, 252), st.tuples(st.integers(0, 700), st.integers(1, 40)), min_size=1,
                                max_size=12))
def test_p2_sync_and_bulk_read_match_sdk(requests):
    ph, port = sdk.PacketHandler(2.0), CapturePort()
    ids = list(requests)
    ph.syncReadTx(port, 132, 4, ids, len(ids), False)
    assert port.sent[0] == InstructionPacket(V2, BROADCAST_ID, Instruction.SYNC_READ,
                                             sync_read_params(132, 4, ids)).encode()
    port.is_using = False  # the SDK would release the port once the replies are in
    group = sdk.GroupBulkRead(port, ph)
    for dxl_id, (address, length) in requests.items():
        group.addParam(dxl_id, address, length)
    assert group.txPacket() == sdk.COMM_SUCCESS
    triples = [(i, a, n) for i, (a, n) in requests.items()]
    assert port.sent[1] == InstructionPacket(V2, BROADCAST_ID, Instruction.BULK_READ,
                                             bulk_read_params(V2, triples)).encode()
    assert parse_bulk_read(V2, decode_packet(port.sent[1], V2).params) == triples


def test_sdk_protocol1_group_bulk_read_raises_type_error():
    """Known SDK regression (field notes): dynamixel-sdk's Protocol 1.0 GroupBulkRead passes an
    extra argument to bulkReadTx. The bridge must read 1.0 servos with READ in rotation."""
    ph, port = sdk.PacketHandler(1.0), CapturePort()
    group = sdk.GroupBulkRead(port, ph)
    group.addParam(1, 36, 2)
    with pytest.raises(TypeError):
        group.txPacket()


# ---------------------------------------------------------------------------------------------
# stuffing


def test_stuffing_examples():
    assert stuff(b("FF FF FD")) == b("FF FF FD FD")
    assert stuff(b("FF FF FF FD 01")) == b("FF FF FF FD FD 01")
    assert stuff(b("FF FD FF FF")) == b("FF FD FF FF")  # no FF FF FD pattern
    assert stuff(b("FF FF FD FF FF FD")) == b("FF FF FD FD FF FF FD FD")
    assert unstuff(b("FF FF FD FD FD")) == b("FF FF FD FD")
    # the length field counts the stuffed byte, the CRC covers it
    pkt = InstructionPacket(V2, 1, Instruction.WRITE, b("14 00 FF FF FD 00")).encode()
    assert pkt[5] | pkt[6] << 8 == 1 + 6 + 1 + 2
    assert b("FF FF FD FD 00") in pkt
    assert decode_packet(pkt, V2).params == b("14 00 FF FF FD 00")


@given(st.lists(framing_bytes, max_size=80))
def test_stuffing_round_trip(data):
    data = bytes(data)
    stuffed = stuff(data)
    assert unstuff(stuffed) == data
    assert b"\xff\xff\xfd\x00" not in b"\x00" + stuffed  # no false header inside a stuffed field
    assert len(stuffed) - len(data) == sum(1 for i in range(2, len(data)) if data[i - 2:i + 1] == b"\xff\xff\xfd")


# ---------------------------------------------------------------------------------------------
# decoding errors


def test_decode_errors_name_the_fault():
    with pytest.raises(ChecksumError, match=r"checksum 0xFA received, 0xFB expected") as e:
        decode_packet(b("FF FF 01 02 01 FA"), V1)
    assert (e.value.expected, e.value.received, e.value.packet_id) == (0xFB, 0xFA, 1)
    with pytest.raises(ChecksumError, match=r"CRC 0x4E18 received, 0x4E19 expected"):
        decode_packet(b("FF FF FD 00 01 03 00 01 18 4E"), V2)
    with pytest.raises(LengthError, match="length field says 7 bytes in all, got 6"):
        decode_packet(b("FF FF 01 03 01 FB"), V1)
    with pytest.raises(LengthError, match="needs at least 6 bytes, got 4"):
        decode_packet(b("FF FF 01 02"), V1)
    with pytest.raises(HeaderError, match="FF FF FD 00"):
        decode_packet(b("FF FF FD 01 01 03 00 01 19 4E"), V2)
    with pytest.raises(IdError):
        decode_packet(b("FF FF FF 02 01 FD"), V1)
    with pytest.raises(IdError):
        decode_packet(b("FF FF FD 00 FD 03 00 01 00 00"), V2)
    with pytest.raises(PacketError, match="instruction 0x55"):
        decode_packet(b("FF FF FD 00 01 03 00 01 19 4E"), V2, "status")
    # the message shows the bytes
    with pytest.raises(PacketError, match=r"\[FF FF 01 02 01 FA\]"):
        decode_packet(b("FF FF 01 02 01 FA"), V1)


def test_parameter_errors_name_the_instruction():
    with pytest.raises(ParameterError, match="READ: needs 2 parameter bytes"):
        parse_read(V1, b("24"))
    with pytest.raises(ParameterError, match="SYNC_WRITE: 5 data bytes are not a whole number of"):
        parse_sync_write(V1, b("1E 02 01 00 08 02 00"))
    with pytest.raises(ParameterError, match="BULK_READ"):
        parse_bulk_read(V1, b("01 02 01 1E"))
    with pytest.raises(ParameterError, match="BULK_WRITE: block for ID 1 announces 2 bytes, has 1"):
        parse_bulk_write(b("01 20 00 02 00 A0"))
    with pytest.raises(ParameterError, match="WRITE: needs an address"):
        parse_write(V2, b("74 00"))


def test_encode_errors():
    with pytest.raises(EncodeError, match="packet ID 300"):
        InstructionPacket(V1, 300, Instruction.PING).encode()
    with pytest.raises(EncodeError, match="0..252"):
        InstructionPacket(V2, 0xFD, Instruction.PING).encode()
    with pytest.raises(EncodeError, match="no bit 7"):
        StatusPacket(V1, 1, 0x80).encode()
    with pytest.raises(EncodeError, match="does not fit in 2 byte"):
        to_le(70000, 2)
    with pytest.raises(EncodeError, match="too long"):
        InstructionPacket(V1, 1, Instruction.WRITE, bytes(250)).encode()
    with pytest.raises(EncodeError, match="SYNC_WRITE data for ID 2 has 1 bytes, not 2"):
        sync_write_params(V1, 30, 2, {1: b("00 01"), 2: b("00")})
    assert to_le(-1, 4) == b("FF FF FF FF") and from_le(b("FF FF FF FF"), signed=True) == -1
    with pytest.raises(ValueError, match="known are 1.0 and 2.0"):
        Protocol.of(3.0)


def test_errors_pickle():
    import pickle

    e = ChecksumError("checksum bad", expected=1, received=2, protocol=V1, data=b"\xff", packet_id=3)
    e2 = pickle.loads(pickle.dumps(e))
    assert type(e2) is ChecksumError and str(e2) == str(e) and (e2.expected, e2.received, e2.packet_id) == (1, 2, 3)
    p = pickle.loads(pickle.dumps(ParameterError("READ", "bad", b"\x01")))
    assert p.instruction == "READ" and "READ: bad" in str(p)


# ---------------------------------------------------------------------------------------------
# (c) the stream parser


PING1 = InstructionPacket(V1, 1, Instruction.PING)
READ2 = InstructionPacket(V1, 2, Instruction.READ, read_params(V1, 36, 2))
P2_WRITE = InstructionPacket(V2, 3, Instruction.WRITE, write_params(V2, 20, b("FF FF FD 00")))  # needs stuffing
P2_READ = InstructionPacket(V2, 4, Instruction.READ, read_params(V2, 132, 4))


@pytest.mark.parametrize("protocol,packets", [(V1, [PING1, READ2]), (V2, [P2_WRITE, P2_READ])])
def test_stream_split_at_every_byte(protocol, packets):
    garbage = b("00 13 FF 37")  # an FF just before a header
    wire = garbage + packets[0].encode() + garbage + packets[1].encode() + b("42")
    for cut in range(len(wire) + 1):
        stream = PacketStream(protocol)
        got = stream.feed(wire[:cut]) + stream.feed(wire[cut:])
        assert got == packets, cut
        assert stream.discarded == 2 * len(garbage) + 1
    stream = PacketStream(protocol)
    assert sum((stream.feed(bytes([x])) for x in wire), []) == packets


def test_stream_reports_corrupt_packets_and_recovers():
    bad = bytearray(READ2.encode())
    bad[-1] ^= 0xFF
    stream = PacketStream(V1)
    got = stream.feed(PING1.encode() + bytes(bad) + PING1.encode())
    assert got[0] == PING1 and got[2] == PING1
    assert isinstance(got[1], CorruptPacket) and got[1].id == 2 and isinstance(got[1].error, ChecksumError)
    assert stream.corrupt == 1
    bad2 = bytearray(P2_READ.encode())
    bad2[9] ^= 0x01
    got = PacketStream(V2).feed(bytes(bad2) + P2_WRITE.encode())
    assert isinstance(got[0], CorruptPacket) and got[0].id == 4 and got[1] == P2_WRITE


def test_stream_partial_packet_waits_then_resyncs():
    stream = PacketStream(V1)
    # noise that looks like a header with a long length swallows the next packet ...
    assert stream.feed(b("FF FF 05 30 02") + PING1.encode()) == []
    assert stream.pending
    # ... until the line goes quiet and the servo gives up on it (inter-byte timeout)
    assert stream.resync() == [PING1]
    assert stream.pending == b""
    # a genuinely partial packet completes when the rest arrives
    wire = READ2.encode()
    assert stream.feed(wire[:5]) == [] and stream.feed(wire[5:]) == [READ2]


def test_stream_ignores_impossible_headers():
    stream = PacketStream(V1)
    # ID 0xFF and length < 2 cannot start a packet: skipped without waiting for more bytes
    assert stream.feed(b("FF FF FF FF 01 FF FF 01 01") + PING1.encode()) == [PING1]
    stream2 = PacketStream(V2)
    assert stream2.feed(b("FF FF FD 00 FD 03 00") + P2_READ.encode()) == [P2_READ]
    # a stuffed FF FF FD FD inside a packet is not a header
    assert PacketStream(V2).feed(P2_WRITE.encode()[7:] + P2_READ.encode()) == [P2_READ]


def test_stream_status_kind():
    stream = PacketStream(V1, "status")
    assert stream.feed(b("FF FF 01 02 24 D8")) == [StatusPacket(V1, 1, 0x24)]
    stream2 = PacketStream(V2, "status")
    assert stream2.feed(b("FF FF FD 00 01 04 00 55 00 A1 0C")) == [StatusPacket(V2, 1, 0)]
    # an instruction packet on a status stream is not taken for a status
    assert stream2.feed(P2_READ.encode() + b("FF FF FD 00 01 04 00 55 00 A1 0C")) == [StatusPacket(V2, 1, 0)]


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300), st.sampled_from([V1, V2]), st.sampled_from(["instruction", "status"]))
def test_stream_never_raises_on_noise(noise, protocol, kind):
    stream = PacketStream(protocol, kind)
    for i in range(0, len(noise), 7):
        stream.feed(noise[i:i + 7])
    while stream.pending:
        stream.resync()


@settings(max_examples=200, deadline=None)
@given(gaps=st.lists(st.binary(max_size=12).map(lambda g: g.replace(b"\xff", b"")), min_size=3, max_size=3),
       protocol=st.sampled_from([V1, V2]), chunk=st.integers(1, 40))
def test_stream_finds_packets_between_noise(gaps, protocol, chunk):
    packets = [PING1, READ2, PING1] if protocol is V1 else [P2_WRITE, P2_READ, P2_WRITE]
    wire = b"".join(g + p.encode() for g, p in zip(gaps, packets))
    stream = PacketStream(protocol)
    got = []
    for i in range(0, len(wire), chunk):
        got += stream.feed(wire[i:i + chunk])
    assert got == packets
