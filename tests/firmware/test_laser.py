"""The simulated laser (sim_firmware.laser) behind MobileSim's laser commands.

* in-process replay of the real ARIA `wander` <-> AMRISim capture with its laser: our replies
  have the same packet types in the same order;
* over real TCP: the exact laser-connect byte strings of the issue give 0x61 scans once per
  SIP cycle whose ranges match the wall's geometry;
* over a pty the laser is off unless `--laser` is given.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from protocol import Command, Packet, StreamDecoder, SyncReply, encode_command, params_for
from protocol.laser import LASER_EXT_ID, LaserPacket, LaserScanAssembler
from sim_firmware.firmware import Firmware
from sim_firmware.laser import LaserConfig, SimLaser
from sim_firmware.robot import SimRobot
from sim_firmware.world import World, load_world

from .conftest import Link, SimProcess, wall_world
from .test_replay import collapse, feed_capture
from .test_replay import read_capture as read_replay_capture

LOG = Path(__file__).resolve().parents[1] / "protocol" / "data" / "aria-amrisim-laser-session.log"
# The issue's byte strings: start -90, end +90, increment 1 deg (x 100), enable (extended).
LASER_CONNECT = [
    bytes.fromhex("fa fb 06 24 1b 5a 00 7e 1b"),
    bytes.fromhex("fa fb 06 25 3b 5a 00 7f 3b"),
    bytes.fromhex("fa fb 06 26 3b 64 00 8a 3b"),
    bytes.fromhex("fa fb 06 23 3b 02 00 25 3b"),
]
HANDSHAKE = [
    bytes.fromhex("fa fb 03 00 00 00"),
    bytes.fromhex("fa fb 03 01 00 01"),
    bytes.fromhex("fa fb 03 02 00 02"),
    bytes.fromhex("fa fb 06 01 3b 01 00 02 3b"),  # OPEN 1 (ARIA)
]


def read_capture() -> list[tuple[float, str, bytes]]:
    return read_replay_capture(LOG)


def test_capture_contains_the_issue_laser_commands() -> None:
    sent = [b for _, d, b in read_capture() if d == "C>R"]
    i = sent.index(LASER_CONNECT[0])
    assert sent[i : i + 4] == LASER_CONNECT


def replay(world: World) -> tuple[list[tuple[float, Packet]], Firmware]:
    p = params_for("p3dx-sh")
    robot = SimRobot(world, p, seed=1, noise=False)
    fw = Firmware(
        robot, p, SyncReply("AMRISim", "Pioneer", "p3dx-sh"), transport="tcp", laser=SimLaser()
    )
    cap = read_capture()
    return feed_capture(fw, cap, cap[-1][0]), fw


def test_replay_laser_capture_reply_types_in_capture_order() -> None:
    cap = read_capture()
    want = [b[3] for _, d, b in cap if d == "R>C"]
    got, fw = replay(load_world("office"))
    got_ids = [pk.id for _, pk in got]
    assert got_ids[:3] == want[:3] == [0, 1, 2]
    # CONFIGpac: AMRISim answered before its first SIP here (after it in the sonar capture,
    # timing); both send exactly one, before the second SIP.
    for ids in (got_ids, want):
        assert ids.count(0x20) == 1
        assert ids.index(0x20) < [k for k, v in enumerate(ids) if v == 0x32][1]
    ours = collapse([i for i in got_ids if i != 0x20])
    theirs = collapse([i for i in want if i != 0x20])
    # echoes, identity, SIPs, then alternating SIP / scan packets
    for seq in (ours, theirs):
        assert seq[:4] == [0, 1, 2, 0x32]
        assert seq[4:] == [0x61, 0x32] * ((len(seq) - 4) // 2) + [0x61] * ((len(seq) - 4) % 2)
    assert abs(len(ours) - len(theirs)) <= 6  # the laser starts 2 cycles later in AMRISim
    assert set(got_ids) == set(want) == {0, 1, 2, 0x20, 0x32, 0x61}
    # every cycle with the laser on: one SIP then the 6 packets of one 181-reading scan
    scans = [pk for _, pk in got if pk.id == LASER_EXT_ID]
    assert len(scans) % 6 == 0 and fw.stats.laser_scans_sent == len(scans) // 6
    assert abs(len(scans) // 6 - len([i for i in want if i == 0x61]) // 6) <= 3
    assert all(LaserPacket.decode(pk).total == 181 for pk in scans)
    assert fw.stats.unknown_commands == 0


def test_laser_commands_under_an_arcos_identity_are_not_laser_commands() -> None:
    """35-38 are ADSEL/GRIPPERVAL/... on a real controller: only MobileSim maps them."""
    p = params_for("p3dx-sh")
    fw = Firmware(
        SimRobot(load_world("empty"), p), p, SyncReply("pioneer-sim", "Pioneer", "p3dx-sh"),
        laser=SimLaser(),
    )  # fmt: skip
    for b in HANDSHAKE + LASER_CONNECT:
        fw.receive_data(b, 0.01)
    fw.advance(0.5)
    assert fw.laser is not None and not fw.laser.enabled
    ids = [pk.id for pk in StreamDecoder().feed(fw.data_to_send())]
    assert 0x32 in ids and LASER_EXT_ID not in ids
    fw.receive_data(encode_command(Command.SIM_LRF_ENABLE, 2), 0.5)
    fw.advance(0.7)
    assert LASER_EXT_ID in [pk.id for pk in StreamDecoder().feed(fw.data_to_send())]


def expected_wall_ranges(cfg: LaserConfig, wall_x: float, half_len: float) -> np.ndarray:
    a = np.radians(np.arange(-90, 91))
    d = (wall_x - cfg.x) / np.cos(a)
    hits = (np.cos(a) > 1e-9) & (np.abs(d * np.sin(a)) <= half_len) & (d <= cfg.max_range)
    return np.where(hits, d, cfg.max_range)


def test_tcp_laser_connect_gives_scans_at_sip_rate_matching_the_wall(
    sim_factory: Callable[..., SimProcess], tmp_path: Path
) -> None:
    world = wall_world(tmp_path, wall_x=2.0)  # start (0, 0, 0), wall x = 2 from y -20 to 20
    sim = sim_factory("--world", world, "--tcp", "127.0.0.1:0", "--noise", "off")
    link = Link(sim.where, tcp=True)
    try:
        for b in HANDSHAKE:
            link.write(b)
        link.expect(0x32)
        for b in LASER_CONNECT:
            link.write(b)
        asm = LaserScanAssembler()
        scans: list[tuple[float, tuple[int, ...]]] = []
        sips: list[float] = []
        end = time.monotonic() + 10.0
        while len(scans) < 21 and time.monotonic() < end:
            for pk in link.poll():
                if pk.id == 0x32:
                    sips.append(time.monotonic())
                elif pk.id == LASER_EXT_ID:
                    s = asm.feed(LaserPacket.decode(pk))
                    if s is not None:
                        scans.append((time.monotonic(), s.ranges))
            link.write(bytes.fromhex("fa fb 03 00 00 00"))  # PULSE-like keep-alive (SYNC0)
    finally:
        link.close()
    assert len(scans) == 21, "no steady laser stream"
    span = scans[-1][0] - scans[1][0]
    rate = 19 / span
    assert 8.0 <= rate <= 12.0  # one scan per 100 ms SIP cycle (MobileSim)
    assert asm.dropped == 0
    want = expected_wall_ranges(LaserConfig(), 2.0, 20.0) * 1000.0
    got = np.array(scans[-1][1], dtype=float)
    assert got.shape == (181,)
    assert np.max(np.abs(got - want)) <= 2.0  # mm: rounding only (noise off)
    assert got[90] == pytest.approx(1979, abs=1)  # straight ahead: 2 m - LaserX 21 mm
    assert got[0] == got[180] == 32000  # along the wall: no echo within 32 m


@pytest.mark.parametrize("laser_flag", [False, True])
def test_pty_laser_off_unless_asked(
    sim_factory: Callable[..., SimProcess], tmp_path: Path, laser_flag: bool
) -> None:
    args = ["--world", wall_world(tmp_path), "--pty", "--identity-name", "MobileSim"]
    sim = sim_factory(*args, *(["--laser"] if laser_flag else []))
    link = Link(sim.where)
    try:
        for b in HANDSHAKE:
            link.write(b)
        link.expect(0x32)
        for b in LASER_CONNECT:
            link.write(b)
        n_sip = 0
        seen = False
        while n_sip < 6 and not seen:
            for pk in link.poll():
                n_sip += pk.id == 0x32
                seen = seen or pk.id == LASER_EXT_ID
    finally:
        link.close()
    assert seen == laser_flag
    assert seen or n_sip >= 6  # waited six SIP cycles for a scan that never came
