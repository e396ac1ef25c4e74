"""linefaults.FaultyDirection: the one framing + fault step that linetap and ``faulty://`` share."""

from __future__ import annotations

import random
from dataclasses import asdict

from protocol.framing import Packet
from sim_firmware.linefaults import Chunk, Faults, FaultyDirection, Out

FAULTS = Faults(garbage=0.3, garbage_len=3, drop=0.2, checksum=0.3, bitflip=0.2, truncate=0.2)
FAULTS.update({"delay": 0.01, "delay_p": 0.3, "delay_extra": 0.1, "duplicate": 0.3})
PACKETS = [Packet(0x20 + i, bytes([i]) * 4).to_bytes() for i in range(8)]
STREAM = b"\x00\x01" + b"".join(PACKETS) + b"\xfa\xfb\x07\x99"  # raw, 8 packets, a partial


def _rows(sent: list[tuple[Chunk, Out]]) -> list[tuple[str, float, str]]:
    return [(o.action, round(o.delay, 6), o.data.hex()) for _, o in sent]


def test_seeded_draws_are_pinned() -> None:
    """Seed 7 on a fixed stream: the bytes the Framer + inject loop gave before the two callers
    shared this class (a changed draw order changes these rows)."""
    line = FaultyDirection(Faults(**asdict(FAULTS)), random.Random(7))
    rows = _rows(line.feed(STREAM, 0.0))
    assert line.flush_stale(0.1) == []  # the partial is not stale yet
    rows += _rows(line.flush_stale(1.0))
    assert rows == [
        ("", 0.01, "0001"),
        ("drop", 0.0, ""),
        ("drop", 0.0, ""),
        ("checksum+bitflip+duplicate", 0.01, "fafb072202020002240c"),
        ("checksum+bitflip+duplicate", 0.01, "fafb072202020002240c"),
        ("truncate+delay+duplicate", 0.11, "fafb0723030303"),
        ("truncate+delay+duplicate", 0.11, "fafb0723030303"),
        ("drop", 0.0, ""),
        ("delay", 0.11, "fafb0725050505052a0f"),
        ("", 0.01, "8c"),  # the garbage burst before packet 6
        ("garbage", 0.01, PACKETS[6].hex()),
        ("truncate+delay", 0.11, "fafb0727"),
        ("", 0.01, "fafb0799"),  # the stale partial, relayed raw
    ]
    st = line.stats
    assert (st.packets, st.raw_bytes, st.dropped, st.duplicated, st.truncated) == (8, 6, 3, 2, 2)
    assert (st.checksum_corrupted, st.bitflipped, st.garbage_bursts, st.delayed) == (1, 1, 1, 3)


def test_draws_are_per_packet_not_per_read() -> None:
    """The same bytes read one at a time give every packet the same faults."""
    whole = FaultyDirection(Faults(**asdict(FAULTS)), random.Random(7))
    split = FaultyDirection(Faults(**asdict(FAULTS)), random.Random(7))
    a = whole.feed(STREAM, 0.0)
    b = [s for i in range(len(STREAM)) for s in split.feed(STREAM[i : i + 1], 0.0)]
    assert [(o.action, o.data) for c, o in a if c.is_packet] == [
        (o.action, o.data) for c, o in b if c.is_packet
    ]
    raw = b"".join(o.data for c, o in a if not c.is_packet)
    assert raw == b"".join(o.data for c, o in b if not c.is_packet)
    assert asdict(whole.stats) == asdict(split.stats)


def test_no_faults_every_byte_in_order() -> None:
    line = FaultyDirection(Faults(), random.Random(0))
    sent = line.feed(STREAM, 0.0) + line.flush_stale(1.0)
    assert b"".join(o.data for _, o in sent) == STREAM
    assert {o.action for c, o in sent if c.is_packet} == {"pass"}
    assert line.stats.packets == len(PACKETS)
