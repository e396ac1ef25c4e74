"""Acceptance (real processes): the emulator on a MobileRobots `.map` world written here, the
daemon over TCP drives in it (a goal, checked on the emulator's true pose) and publishes the
simulated laser on `<p>/laser`; a malformed `.map` is refused by `pioneer-sim`."""

from __future__ import annotations

import math
import queue
import subprocess
import sys
import time
from pathlib import Path

from bridge.messages import Laser

from .conftest import free_port
from .procs import start_daemon, start_sim, true_poses, watcher

K = 5.0
# A corridor 3 m wide along x, the robot at home (0, 0) facing +x, goal 2.5 m ahead.
MAP = """2D-Map
MinPos: -2000 -1500
MaxPos: 8000 1500
NumPoints: 0
NumLines: 2
Cairn: RobotHome 0 0 0 "" ICON "home"
Cairn: Goal 2500 0 0 "" ICON "ahead"
LINES
-2000 1500 8000 1500
-2000 -1500 8000 -1500
"""


def test_daemon_drives_to_a_goal_in_a_map_world_and_publishes_laser(tmp_path: Path) -> None:
    mp = tmp_path / "corridor.map"
    mp.write_text(MAP)
    sim, url = start_sim(tmp_path, mode="tcp", scale=K, world=str(mp))
    ep = f"tcp/127.0.0.1:{free_port()}"
    d = start_daemon(tmp_path, port=url, endpoint=ep, scale=K)
    scans: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    try:
        with watcher(ep, "pioneer/t1") as w:
            sub = w.session.declare_subscriber(
                "pioneer/t1/laser", lambda s: scans.put(s.payload.to_bytes())
            )
            w.wait_for(lambda w: w.status.link == "connected", 20, "connected")
            first = Laser.model_validate_json(scans.get(timeout=10))
            assert len(first.ranges) == 181 and first.max_range == 32.0
            assert first.angle_min == -math.pi / 2
            assert math.isclose(first.angle_increment, math.radians(1.0))
            # at home: the walls 1.5 m to either side, nothing within 32 m straight ahead
            assert abs(first.ranges[0] - 1.5) < 0.05 and abs(first.ranges[180] - 1.5) < 0.05
            assert first.ranges[90] == 32.0
            rep = w.goal(2.5, 0.0)
            assert rep.accepted
            w.wait_for(
                lambda w: w.nav.last_result is not None and w.nav.last_result.id == rep.id,
                60 / K + 20,
                "goal ended",
            )
            assert w.nav.last_result is not None and w.nav.last_result.outcome == "reached"
            # laser still streaming, one scan per SIP: count over 2 simulated seconds
            t_end = time.monotonic() + 2.0 / K
            while not scans.empty():
                scans.get()
            n = 0
            while time.monotonic() < t_end:
                try:
                    scans.get(timeout=0.05)
                    n += 1
                except queue.Empty:
                    pass
            assert 14 <= n <= 26, n
            sub.undeclare()
    finally:
        d.stop()
        sim.stop()
    _, x, y = true_poses(sim.text())[-1]
    assert math.hypot(x - 2.5, y) < 0.6  # the emulator's true pose: at the goal
    assert x > 1.5


def test_pioneer_sim_refuses_a_malformed_map_with_its_line(tmp_path: Path) -> None:
    mp = tmp_path / "bad.map"
    mp.write_text(MAP.replace("-2000 -1500 8000 -1500", "-2000 -1500 x 0"))
    r = subprocess.run(
        [sys.executable, "-m", "sim_firmware", "-m", str(mp)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2 and r.stdout == ""
    assert f"{mp}:10: expected a line 'x1 y1 x2 y2' (mm)" in r.stderr
