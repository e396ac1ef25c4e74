"""Replay the real ARIA <-> AMRISim capture (aria-amrisim-session.log) against our firmware.

The C>R bytes are fed at their capture times; the replies must have the same packet IDs in the
same order as the capture's R>C lines (echoes, SYNC2 reply, SIPs after OPEN, CONFIGpac after
CONFIG), and the SIPs must show the same motion (ARIA's SETA 300 ramp to VEL 200, RVEL 20).
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest

from protocol import ConfigPacket, Packet, Sip, StreamDecoder, SyncReply, params_for
from sim_firmware.firmware import Firmware
from sim_firmware.robot import SimRobot
from sim_firmware.world import load_world

# the real ARIA <-> AMRISim capture, kept in the repo beside the protocol tests
LOG = Path(__file__).resolve().parents[1] / "protocol" / "data" / "aria-amrisim-session.log"


def read_capture(log: Path = LOG) -> list[tuple[float, str, bytes]]:
    """A capture's packets as (seconds, direction, bytes)."""
    rows = []
    for line in log.read_text().splitlines():
        parts = line.split()
        if len(parts) >= 3 and parts[1] in ("C>R", "R>C"):
            rows.append((float(parts[0]), parts[1], bytes.fromhex("".join(parts[2:]))))
    return rows


def collapse(ids: list[int]) -> list[int]:
    """Runs of SIPs collapse to one entry (timing jitter moves SIP counts by one)."""
    return [k for k, _ in itertools.groupby(ids)]


def replay() -> tuple[list[tuple[float, Packet]], Firmware]:
    p = params_for("p3dx-sh")
    robot = SimRobot(load_world("empty"), p, seed=1, noise=False)
    fw = Firmware(robot, p, SyncReply("AMRISim", "Pioneer", "p3dx-sh"), transport="tcp")
    return feed_capture(fw, read_capture(), 4.6), fw


def feed_capture(
    fw: Firmware, capture: list[tuple[float, str, bytes]], end: float
) -> list[tuple[float, Packet]]:
    """The capture's C>R bytes into ``fw`` at their times (1 ms steps) until ``end``; the
    packets it answers with, stamped."""
    dec = StreamDecoder()
    out: list[tuple[float, Packet]] = []
    inputs = [(t, b) for t, d, b in capture if d == "C>R"]
    t, i = 0.0, 0
    while t < end:
        t = round(t + 0.001, 6)
        while i < len(inputs) and inputs[i][0] <= t:
            fw.receive_data(inputs[i][1], t)
            i += 1
        fw.advance(t)
        out.extend((t, pk) for pk in dec.feed(fw.data_to_send()))
    return out


def test_replay_reply_ids_in_capture_order() -> None:
    cap = read_capture()
    close_t = next(t for t, d, b in cap if d == "C>R" and b[3] == 2 and t > 1.0)
    want = [Packet.from_bytes(b) for t, d, b in cap if d == "R>C" and t < close_t]
    got, fw = replay()
    got_ids = [pk.id for t, pk in got]
    assert collapse(got_ids) == collapse([p.id for p in want])
    assert got_ids[:5] == [0, 1, 2, 0x32, 0x20]  # echoes, identity, first SIP then CONFIGpac
    n_sip = sum(1 for i in got_ids if i == 0x32)
    assert abs(n_sip - sum(1 for p in want if p.id == 0x32)) <= 2
    assert all(t < close_t + 0.01 for t, _ in got)  # nothing after CLOSE
    assert fw.stats.closes == 1 and fw.stats.unknown_commands == 0


def test_replay_bytes_and_layout_match_capture() -> None:
    cap = read_capture()
    got, _ = replay()
    r2c = [b for _, d, b in cap if d == "R>C"]
    assert [pk.to_bytes() for _, pk in got[:3]] == r2c[:3]  # byte-identical handshake
    ours = [Sip.decode(pk) for _, pk in got if pk.id == 0x32]
    theirs = [Sip.decode(Packet.from_bytes(b)) for b in r2c if b[3] == 0x32]
    assert {len(s.to_bytes()) for s in ours} == {len(theirs[0].to_bytes())}  # N = 38 + 3*16
    assert ours[0].tail_fields == theirs[0].tail_fields
    # Motors off (sonar on) until ENABLE 1, on until ENABLE 0 just before CLOSE.
    assert [k for k, _ in itertools.groupby(s.flags for s in ours)] == [0x1E, 0x1F, 0x1E]
    assert [k for k, _ in itertools.groupby(s.flags for s in theirs)] == [0x1E, 0x1F, 0x1E]
    cfg_o = ConfigPacket.decode(next(pk for _, pk in got if pk.id == 0x20))
    cfg_t = ConfigPacket.decode(Packet.from_bytes(next(b for b in r2c if b[3] == 0x20)))
    for f in ("robot_type", "subtype", "serial_number", "name", "sip_cycle", "watchdog"):
        assert getattr(cfg_o, f) == getattr(cfg_t, f), f
    assert cfg_o.reset_baud == cfg_t.reset_baud == 2
    # Same motion as AMRISim: 300 mm/s^2 ramp to 200 mm/s, then 20 deg/s.
    last_o, last_t = ours[-1], theirs[-2]
    assert abs(last_o.x - last_t.x) <= 15  # mm (p3dx-sh DistConv 1.0)
    assert abs(last_o.y - last_t.y) <= 5
    dth = (last_o.th - last_t.th) * 360.0 / 4096.0
    assert abs(dth) <= 3.0
    peak = max(theirs, key=lambda s: s.left_vel)
    assert max(s.left_vel for s in ours) == pytest.approx(peak.left_vel, abs=2)
    assert math.isclose(ours[-1].battery_x10 or 0, 130, abs_tol=1)
