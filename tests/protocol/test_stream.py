"""StreamDecoder: resynchronisation, error counting, bounded buffer, seeded fuzz (§1.7)."""

from __future__ import annotations

import random

import pytest

from protocol import Packet, StreamDecoder, frame

from .conftest import h

VEL = h("FA FB 06 0B 3B 2C 01 37 3C")
SYNC0 = h("FA FB 03 00 00 00")


def feed_all(d: StreamDecoder, data: bytes, chunk: int = 1) -> list[Packet]:
    out: list[Packet] = []
    for i in range(0, len(data), chunk):
        out += d.feed(data[i : i + chunk])
    return out


@pytest.mark.parametrize("chunk", [1, 2, 3, 1000])
def test_fa_fa_fb_is_found(chunk: int) -> None:
    d = StreamDecoder()
    got = feed_all(d, b"\xfa" + VEL + b"\xfa\xfa\xfa" + SYNC0, chunk)
    assert got == [Packet.from_bytes(VEL), Packet(0)]
    assert d.stats.junk_bytes == 4 and d.stats.packets == 2


def test_junk_and_wms2_prefix_skipped() -> None:
    d = StreamDecoder()
    assert d.feed(b"WMS2\r\x00\xfb\xfb" + VEL) == [Packet.from_bytes(VEL)]
    assert d.stats.junk_bytes == 8


def test_bad_checksum_rescans_inside_rejected_bytes() -> None:
    d = StreamDecoder()
    # a corrupt header whose count swallows the next, intact packet
    garbage = b"\xfa\xfb\x0c\x01\x02"  # count 12 would cover 10 of VEL's 9 bytes + more
    got = feed_all(d, garbage + VEL + SYNC0, 1)
    assert got == [Packet.from_bytes(VEL), Packet(0)]
    assert d.stats.bad_checksum == 1


@pytest.mark.parametrize("count", [0, 1, 2, 250, 255])
def test_impossible_lengths_rejected(count: int) -> None:
    d = StreamDecoder()
    assert d.feed(bytes([0xFA, 0xFB, count]) + VEL) == [Packet.from_bytes(VEL)]
    assert d.stats.bad_length == 1


def test_packet_after_garbage_not_lost_when_link_goes_quiet() -> None:
    d = StreamDecoder()
    assert d.feed(b"\xfa\xfb\xf0" + SYNC0) == []  # waits: count 240 could still be real
    assert d.drop_partial() == [Packet(0)]
    assert d.stats.abandoned == 1 and d.buffered == 0
    assert d.drop_partial() == []


def test_max_count_packet_and_overflow() -> None:
    big = frame(b"\x20" + bytes(range(246)))
    assert len(big) == 252
    assert StreamDecoder().feed(big) == [Packet(0x20, bytes(range(246)))]
    small = StreamDecoder(max_buffer=64)
    assert small.feed(big + VEL) == [Packet.from_bytes(VEL)]
    assert small.stats.overflow == 1
    with pytest.raises(ValueError):
        StreamDecoder(max_buffer=5)


def test_buffer_bounded_on_huge_input() -> None:
    d = StreamDecoder(max_buffer=4096)
    rng = random.Random(7)
    blob = bytes(rng.getrandbits(8) for _ in range(200_000)) + VEL
    got = d.feed(blob)
    assert got[-1] == Packet.from_bytes(VEL)
    assert d.buffered == 0


def _random_packet(rng: random.Random) -> bytes:
    pid = rng.choice([0x32, 0x20, 0x90, 0x62, 0x02, rng.randrange(256)])
    n = rng.choice([0, 1, 2, 8, rng.randrange(0, 120), rng.randrange(0, 247)])
    payload = bytes(rng.choice([0xFA, 0xFB, rng.randrange(256)]) for _ in range(n))
    return frame(bytes([pid]) + payload)


def _junk(rng: random.Random) -> bytes:
    n = rng.choice([1, 2, 3, rng.randrange(1, 64)])
    return bytes(rng.choice([0xFA, 0xFB, 0x00, 0x03, rng.randrange(256)]) for _ in range(n))


@pytest.mark.parametrize("seed", range(25))
def test_fuzz_recovers_every_intact_packet_in_order(seed: int) -> None:
    rng = random.Random(seed)
    stream = bytearray()
    intact: list[bytes] = []
    for _ in range(150):
        kind = rng.random()
        pkt = _random_packet(rng)
        if kind < 0.55:
            intact.append(pkt)
            stream += pkt
        elif kind < 0.7:
            stream += _junk(rng)
        elif kind < 0.85:
            # truncated by >= 3 bytes: a packet cut 1 byte short whose last byte is FA would be
            # completed, validly, by the next packet's FA (the bytes really form a packet)
            stream += pkt[: rng.randrange(1, len(pkt) - 2)]
        else:
            b = bytearray(pkt)  # one bit flipped anywhere after the header
            i = rng.randrange(2, len(b))
            b[i] ^= 1 << rng.randrange(8)
            stream += b
    d = StreamDecoder()
    got: list[bytes] = []
    i = 0
    while i < len(stream):  # random chunking, including 1-byte feeds
        n = rng.choice([1, 1, 2, 5, 64, 300, 4096])
        got += [p.to_bytes() for p in d.feed(bytes(stream[i : i + n]))]
        i += n
    while d.buffered >= 3:  # end of stream: give up on any pending candidate
        got += [p.to_bytes() for p in d.drop_partial()]
    it = iter(got)
    assert all(any(g == p for g in it) for p in intact), "an intact packet was lost"
    assert len(got) - len(intact) <= 1  # a random false positive is ~2^-16 per candidate
    s = d.stats
    assert s.packets == len(got) and s.bad_checksum + s.bad_length > 0
