"""Laser packets 0x60/0x61 (protocol.laser): the real AMRISim capture decodes, re-encodes byte for
byte, and assembles into whole scans; the encoder splits scans as AMRISim does."""

from __future__ import annotations

from pathlib import Path

import pytest

from protocol import Packet, ProtocolError
from protocol.laser import (
    FLAG_MOVED,
    LASER_EXT_ID,
    LASER_ID,
    LaserPacket,
    LaserScanAssembler,
    encode_scan,
)

LOG = Path(__file__).resolve().parent / "data" / "aria-amrisim-laser-session.log"


def capture_laser_packets() -> list[bytes]:
    out = []
    for line in LOG.read_text().splitlines():
        parts = line.split()
        if len(parts) >= 3 and parts[1] == "R>C":
            b = bytes.fromhex("".join(parts[2:]))
            if b[3] == LASER_EXT_ID:
                out.append(b)
    return out


def test_capture_laser_packets_round_trip_byte_for_byte() -> None:
    raw = capture_laser_packets()
    assert len(raw) == 90  # 15 scans of 6 packets
    for b in raw:
        lp = LaserPacket.decode(Packet.from_bytes(b))
        assert lp.extended and lp.total == 181
        assert lp.to_bytes() == b


def test_capture_assembles_into_181_reading_scans_split_32_per_packet() -> None:
    asm = LaserScanAssembler()
    scans = []
    sizes = []
    for b in capture_laser_packets():
        lp = LaserPacket.decode(Packet.from_bytes(b))
        sizes.append(len(lp.ranges))
        s = asm.feed(lp)
        if s is not None:
            scans.append(s.ranges)
    assert len(scans) == 15 and asm.dropped == 0
    assert sizes[:6] == [32, 32, 32, 32, 32, 21]
    assert all(len(s) == 181 for s in scans)
    # AMRISim's first reading (-90 deg) in the first scan: 0x02a7 mm
    assert scans[0][0] == 0x02A7
    lp = LaserPacket.decode(Packet.from_bytes(capture_laser_packets()[0]))
    assert lp.ranges_m()[0] == pytest.approx(0.679)


def test_encode_scan_matches_amrisim_split_and_decodes_back() -> None:
    ranges = list(range(1000, 1181))
    pkts = encode_scan(ranges, moved=True)
    assert [len(b) for b in pkts] == [173] * 5 + [118]  # 0xaa + 3, 0x73 + 3 as in the capture
    asm = LaserScanAssembler()
    got = [asm.feed(LaserPacket.decode(Packet.from_bytes(b))) for b in pkts]
    assert got[:-1] == [None] * 5
    last = got[-1]
    assert last is not None and last.ranges == tuple(ranges)
    assert last.ranges_m()[0] == 1.0
    first = LaserPacket.decode(Packet.from_bytes(pkts[0]))
    assert first.flags == FLAG_MOVED and first.device == 0
    assert LaserPacket.decode(Packet.from_bytes(pkts[1])).flags == 0


def test_plain_0x60_packet_carries_the_pose_and_no_reflectance() -> None:
    lp = LaserPacket(3, 0, (10, 20, 30), extended=False, pose=(-5, 7, 90))
    back = LaserPacket.decode(Packet.from_bytes(lp.to_bytes()))
    assert back == lp and back.packet_id == LASER_ID and back.reflectance == ()


def test_assembler_drops_a_broken_scan_and_resyncs() -> None:
    pkts = [LaserPacket.decode(Packet.from_bytes(b)) for b in encode_scan(list(range(100)))]
    asm = LaserScanAssembler()
    assert asm.feed(pkts[1]) is None  # joined mid-scan: ignored
    assert asm.feed(pkts[0]) is None
    assert asm.feed(pkts[2]) is None  # packet 1 lost: restart
    assert asm.dropped == 1
    for p in pkts:
        out = asm.feed(p)
    assert out is not None and out.ranges == tuple(range(100)) and asm.scans == 1


@pytest.mark.parametrize(
    "payload",
    [
        b"\xb5\x00",  # truncated header
        b"\x02\x00\x00\x00\x03" + b"\x00" * 10,  # 3 readings beyond total 2
        b"\x01\x00\x00\x00\x01\x10\x00\x00\x00",  # reading cut short
        b"\x01\x00\x00\x00\x01\x10\x00\x00\x00\x00\x00\x00\x00\x00",  # 3 junk bytes
    ],
)
def test_malformed_laser_packets_raise(payload: bytes) -> None:
    with pytest.raises(ProtocolError):
        LaserPacket.decode(Packet(LASER_EXT_ID, payload))
