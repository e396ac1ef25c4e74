"""Several robots in one world (`-r MODEL:NAME` twice, consecutive TCP ports from `-p PORT`), as
MobileSim serves them: each robot's sonar and laser see the other robot."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable

import pytest

from protocol import Sip
from protocol.laser import LASER_EXT_ID, LaserPacket, LaserScanAssembler
from tests.conftest import MapWriter

from .conftest import Link, SimProcess
from .test_laser import HANDSHAKE, LASER_CONNECT

CORRIDOR = """2D-Map
NumLines: 2
Cairn: RobotHome 0 0 0 "" ICON "home"
LINES
-2000 1500 8000 1500
-2000 -1500 8000 -1500
"""


def consecutive_free_ports(n: int) -> int:
    for _ in range(50):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            base = int(s.getsockname()[1])
        socks = []
        try:
            for i in range(n):
                t = socket.socket()
                socks.append(t)
                t.bind(("127.0.0.1", base + i))
            return base
        except OSError:
            continue
        finally:
            for t in socks:
                t.close()
    raise AssertionError("no run of free ports")


def connect(where: str) -> Link:
    link = Link(where, tcp=True)
    for b in HANDSHAKE:
        link.write(b)
    link.expect(0x32)
    return link


def test_two_robots_on_consecutive_ports_see_each_other(
    sim_factory: Callable[..., SimProcess], map_file: MapWriter
) -> None:
    mp = map_file(CORRIDOR)
    port = consecutive_free_ports(2)
    sim = sim_factory(
        "-m", str(mp), "-r", "p3dx-sh:robot1", "-r", "p3dx-sh:robot2", "-p", str(port),
        "--noise", "off",
    )  # fmt: skip
    assert sim.ready == f"TCP 127.0.0.1:{port} 127.0.0.1:{port + 1}"
    w1, w2 = sim.where.split()
    # robot 1 at home (0, 0), robot 2 one metre to its left (0, 1), both facing +x
    l1, l2 = connect(w1), connect(w2)
    try:
        s1 = Sip.decode(l1.expect(0x32))
        s2 = Sip.decode(l2.expect(0x32))
        r1 = {r.number: r.range for r in s1.sonar}
        r2 = {r.number: r.range for r in s2.sonar}
        # sonar 0 points left from y = +136 mm: robot 2's side at 1000 - 250 mm
        assert r1[0] == pytest.approx(1000 - 136 - 250, abs=10)
        # robot 2's sonar 7 points right from y = -136 mm: robot 1; its sonar 0 the wall
        assert r2[7] == pytest.approx(1000 - 136 - 250, abs=10)
        assert r2[0] == pytest.approx(500 - 136, abs=10)
        for b in LASER_CONNECT:
            l1.write(b)
        asm = LaserScanAssembler()
        scan = None
        end = time.monotonic() + 10.0
        while scan is None and time.monotonic() < end:
            for pk in l1.poll():
                if pk.id == LASER_EXT_ID:
                    scan = asm.feed(LaserPacket.decode(pk)) or scan
        assert scan is not None, "no laser scan from robot 1"
        assert scan.ranges[180] == pytest.approx(750, abs=10)  # +90 deg: robot 2
        assert scan.ranges[0] == pytest.approx(1500, abs=2)  # -90 deg: the wall
    finally:
        l1.close()
        l2.close()
    assert "robot 2 p3dx-sh 'robot2' at (0.000, 1.000, 0.0 deg)" in sim.stderr()
