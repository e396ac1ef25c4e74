"""Real `python -m sim_firmware --pty` processes, driven over the pty with pyserial."""

from __future__ import annotations

import functools
import itertools
import math
import os
import signal
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import serial

from protocol import (
    ClientConnection,
    ConfigReceived,
    Connected,
    RobotWasOpen,
    Sip,
    SipReceived,
    encode_command,
)

from .conftest import TIMEOUT, Client, Link, SimProcess, is_a, wait_for, wall_world

SimFactory = Callable[..., SimProcess]
SYNC = [encode_command(i) for i in range(3)]


def handshake_raw(link: Link, open_cmd: bytes, junk: bytes = b"") -> bytes:
    link.write(junk + SYNC[0])
    assert link.expect(0).payload == b""
    link.write(SYNC[1])
    link.expect(1)
    link.write(SYNC[2])
    ident = link.expect(2).payload
    link.write(open_cmd)
    return ident


def sips(link: Link) -> list[tuple[float, Sip]]:
    return [(t, Sip.decode(p)) for t, p in link.packets if p.id in (0x32, 0x33)]


def connect(where: str, **kw: object) -> Client:
    c = Client(Link(where), ClientConnection(**kw))  # type: ignore[arg-type]
    c.start()
    c.until(is_a(Connected))
    return c


def test_aria_style_handshake_with_wms2_and_sip_rate(sim_factory: SimFactory) -> None:
    sim = sim_factory("--world", "empty", "--pty", "--noise", "off")
    assert sim.ready.startswith("PTY /dev/")
    link = Link(sim.where)
    ident = handshake_raw(link, encode_command(1, 1), junk=b"WMS2\r")
    assert ident == b"pioneer-sim\x00Pioneer\x00p3dx-sh\x00"
    link.expect(0x32)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 2.2:
        link.poll()
    ts = [t for t, _ in sips(link)]
    gaps = [b - a for a, b in itertools.pairwise(ts)]
    assert 19 <= len(ts) <= 24
    assert statistics.mean(gaps) == pytest.approx(0.1, abs=0.01)  # 10 Hz in real time
    s = sips(link)[-1][1]
    assert s.flags == 0x1E and len(s.sonar) == 16  # motors off, sonar on (§2.1 step 4)
    link.close()


def test_p2os_style_open_without_argument(sim_factory: SimFactory) -> None:
    sim = sim_factory("--world", "empty", "--pty", "--time-scale", "4")
    link = Link(sim.where)
    handshake_raw(link, encode_command(1) + encode_command(0))  # OPEN, PULSE, no args
    link.expect(0x32)
    link.close()


def test_sip_timestamps_at_time_scale(sim_factory: SimFactory) -> None:
    """At --time-scale 5 SIPs come 5x faster in real time (period in simulated time)."""
    sim = sim_factory("--world", "empty", "--pty", "--time-scale", "5")
    link = Link(sim.where)
    handshake_raw(link, encode_command(1, 1))
    link.expect(0x32)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 1.0:
        link.poll()
        if time.monotonic() - t0 > 0.3:
            link.write(SYNC[0])  # PULSE keeps the (1.6 s real) watchdog happy
    ts = [t for t, _ in sips(link)]
    rate = (len(ts) - 1) / (ts[-1] - ts[0])
    assert rate == pytest.approx(50.0, rel=0.15)
    link.close()


def test_drive_vel_changes_odometry_by_expected_amount(sim_factory: SimFactory) -> None:
    sim = sim_factory("--world", "empty", "--pty", "--time-scale", "4", "--noise", "off")
    c = connect(sim.where)
    c.until(is_a(ConfigReceived))
    c.send(encode_command(11, 400))
    n = [0]

    def steady(e: object) -> bool:
        if isinstance(e, SipReceived) and e.sip.left_vel == 400:
            n[0] += 1
            c.send(encode_command(0))  # keep-alive
        return n[0] >= 25

    c.until(steady)
    run = [e.sip for _, e in c.events if isinstance(e, SipReceived) and e.sip.left_vel == 400]
    # 24 SIP periods of 0.1 s simulated at 400 mm/s = 960 mm (p3dx-sh: 1 mm per unit)
    assert (run[24].x - run[0].x) & 0x7FFF == pytest.approx(960, abs=3)
    assert run[24].y == run[0].y == 0
    c.link.close()


def test_sonar_matches_wall_geometry(sim_factory: SimFactory, tmp_path: Path) -> None:
    world = wall_world(tmp_path, 2.0)
    sim = sim_factory("--world", world, "--pty", "--seed", "7", "--time-scale", "4")
    link = Link(sim.where)
    handshake_raw(link, encode_command(1, 1))
    for _ in range(5):
        link.expect(0x32)
    # discs 3/4 at (166, +-27) mm, +-10 deg, 15 deg cone: nearest ray 2.5 deg off the normal
    want = (2000 - 166) / math.cos(math.radians(2.5))
    front: list[int] = []
    for _, s in sips(link):
        r = {x.number: x.range for x in s.sonar}
        front += [r[3], r[4]]
        assert r[0] == r[7] == 5000  # along the wall: no echo (max range)
        assert r[11] == 5000  # rear
    echoes = [x for x in front if x != 5000]  # realistic noise: 1 % dropouts
    assert len(echoes) >= len(front) - 2
    assert all(abs(x - want) < 130 for x in echoes)  # ~4 sigma of 1 cm + 1 %
    assert statistics.median(echoes) == pytest.approx(want, abs=30)


def test_watchdog_stops_robot_after_2s_silence(sim_factory: SimFactory) -> None:
    sim = sim_factory("--world", "empty", "--pty", "--time-scale", "4", "--noise", "off")
    c = connect(sim.where)
    c.send(encode_command(11, 300))
    c.until(lambda e: isinstance(e, SipReceived) and e.sip.left_vel == 300)
    t_last = c.link.last_write  # silence from here: only read
    stopped = None
    end = time.monotonic() + TIMEOUT
    while stopped is None and time.monotonic() < end:
        for p in c.link.poll():
            if p.id == 0x32 and Sip.decode(p).left_vel == 0:
                stopped = time.monotonic()
    assert stopped is not None
    sim_silence = (stopped - t_last) * 4
    assert 2.0 <= sim_silence <= 2.0 + 1.0 + 0.6  # watchdog + 1 s decel at 0.3 m/s^2 + slack
    assert "watchdog: no packet" in sim.stderr()
    c.link.close()


def test_collision_sets_stall(sim_factory: SimFactory, tmp_path: Path) -> None:
    world = wall_world(tmp_path, 1.2)
    sim = sim_factory("--world", world, "--pty", "--time-scale", "5", "--noise", "off")
    c = connect(sim.where)
    c.send(encode_command(11, 400))

    def stalled(e: object) -> bool:
        if isinstance(e, SipReceived):
            c.send(encode_command(0))
            return e.sip.stall_bumpers & 0x0101 == 0x0101
        return False

    c.until(stalled)
    c.link.close()


def test_reconnect_after_close(sim_factory: SimFactory) -> None:
    sim = sim_factory("--world", "empty", "--pty", "--time-scale", "2")
    for n in (1, 2):
        c = connect(sim.where)
        c.until(is_a(SipReceived))
        c.conn.close()  # STOP, CLOSE
        c.flush()
        c.link.close()
        wait_for(functools.partial(_closes_logged, sim, n))


def _closes_logged(sim: SimProcess, n: int) -> bool:
    return sim.stderr().count("CLOSE at") == n


def test_still_open_robot_recovery(sim_factory: SimFactory) -> None:
    """A client vanishes without CLOSE; the next one sees SIPs in reply to SYNC0 (§2.2)."""
    sim = sim_factory("--world", "empty", "--pty", "--time-scale", "2")
    c = connect(sim.where)
    c.until(is_a(SipReceived))
    c.link.close()  # no CLOSE: the controller stays open
    c2 = Client(Link(sim.where))
    c2.start()
    c2.until(is_a(RobotWasOpen))
    c2.until(is_a(Connected))
    c2.until(is_a(SipReceived))
    c2.link.close()


def test_unknown_commands_counted_and_clean_exit(sim_factory: SimFactory) -> None:
    sim = sim_factory("--world", "empty", "--pty")
    c = connect(sim.where)
    for cmd in (encode_command(200, 1), encode_command(14), encode_command(201)):
        c.send(cmd)
    c.until(is_a(ConfigReceived))  # the client's own CONFIG request
    c.send(encode_command(18, 1))  # replied after the next SIP: all commands before it handled
    c.until(is_a(ConfigReceived))
    c.link.close()
    assert sim.stop(signal.SIGINT) == 0
    assert "unknown=3" in sim.stderr()


def test_config_reply_decodes(sim_factory: SimFactory) -> None:
    sim = sim_factory("--world", "empty", "--pty", "--robot", "p3dx", "--identity-name", "Robbie")
    c = connect(sim.where)
    ev = c.until(is_a(ConfigReceived))
    assert isinstance(ev, ConfigReceived)
    cfg = ev.cfg
    assert (cfg.robot_type, cfg.subtype, cfg.name) == ("Pioneer", "p3dx", "Robbie")
    assert (cfg.watchdog, cfg.sip_cycle, cfg.reset_baud) == (2000, 100, 2)
    c.link.close()


def test_link_symlink_and_sigusr1_unplug(sim_factory: SimFactory, tmp_path: Path) -> None:
    link_path = tmp_path / "pioneer"
    sim = sim_factory(
        "--world", "empty", "--pty", "--link", str(link_path), "--unplug-seconds", "0.5"
    )
    assert sim.ready == f"PTY {link_path}"
    assert os.readlink(link_path).startswith("/dev/pts/")
    c = connect(str(link_path))
    c.until(is_a(SipReceived))
    sim.send_signal(signal.SIGUSR1)
    with pytest.raises(serial.SerialException):
        end = time.monotonic() + TIMEOUT
        while time.monotonic() < end:
            c.link.read(0.05)
    c.link.close()
    wait_for(lambda: "REPLUG" in sim.stderr() and link_path.is_symlink())
    # The controller stayed open: the new client meets a still-open robot.
    c2 = Client(Link(str(link_path)))
    c2.start()
    c2.until(is_a(RobotWasOpen))
    c2.until(is_a(Connected))
    c2.link.close()
    assert sim.stop() == 0
    assert not link_path.exists()


def test_baud_pacing_limits_wire_rate(sim_factory: SimFactory) -> None:
    """--baud 4800: 480 bytes/s at most, below the ~850 bytes/s of 10 full SIPs (§2.6)."""
    sim = sim_factory("--world", "empty", "--pty", "--baud", "4800")
    link = Link(sim.where)
    handshake_raw(link, encode_command(1, 1))
    link.expect(0x32)
    total, t0 = 0, time.monotonic()
    while time.monotonic() - t0 < 1.5:
        total += len(link.read(0.05))
        link.write(SYNC[0])
    rate = total / (time.monotonic() - t0)
    assert 300 < rate <= 480 * 1.1
    link.close()
    sim.stop()
    assert "dropped=0" not in sim.stderr()  # the firmware outran the line: SIPs dropped
