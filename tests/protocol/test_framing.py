"""§1.1/§1.2 framing and checksum, §8.1 worked examples."""

from __future__ import annotations

import pytest

from protocol import Packet, ProtocolError, checksum, frame

from .conftest import h


@pytest.mark.parametrize(
    ("body", "ck"),
    [
        ("0B 3B 2C 01", 0x373C),  # VEL 300
        ("15 1B 14 00", 0x291B),  # RVEL -20
        ("EE 2B 02 68 69", 0xF0FA),  # odd length: XOR leftover
        ("20 3B FB 05", 0x1B40),  # 16-bit overflow dropped
        ("00", 0x0000),
        ("01", 0x0001),
        ("04 3B 01 00", 0x053B),  # MAN ENABLE example
    ],
)
def test_checksum_worked_examples(body: str, ck: int) -> None:
    assert checksum(h(body)) == ck


def test_frame_vel_300() -> None:
    assert frame(h("0B 3B 2C 01")) == h("FA FB 06 0B 3B 2C 01 37 3C")


def test_checksum_accepts_views_and_long_bodies() -> None:
    body = bytes(range(256)) * 3
    ref = 0
    for i in range(0, len(body) - 1, 2):
        ref = (ref + (body[i] << 8 | body[i + 1])) & 0xFFFF
    assert checksum(body) == ref
    assert checksum(memoryview(body)[:5]) == checksum(body[:5])
    assert checksum(bytearray(body[:7])) == checksum(body[:7])


def test_packet_roundtrip_and_errors() -> None:
    p = Packet(0x0B, h("3B 2C 01"))
    raw = p.to_bytes()
    assert raw == h("FA FB 06 0B 3B 2C 01 37 3C")
    assert Packet.from_bytes(raw) == p
    bad = raw[:-1] + b"\x00"
    with pytest.raises(ProtocolError, match="checksum"):
        Packet.from_bytes(bad)
    with pytest.raises(ProtocolError):
        Packet.from_bytes(raw[:-1])
    with pytest.raises(ProtocolError):
        Packet.from_bytes(h("FA FB 02 00 00"))
    with pytest.raises(ProtocolError):
        Packet(256)
    with pytest.raises(ProtocolError):
        Packet(1, bytes(247))
    assert len(Packet(1, bytes(246)).to_bytes()) == 252  # count 249, the maximum
    with pytest.raises(ProtocolError):
        frame(b"")
    assert issubclass(ProtocolError, ValueError)
