"""The emulator's firmware on a MobileRobots `.map` world written here (in this process, as
``sim://<file>.map?tcp=1&laser=1``: a MobileSim-style TCP session with its laser), the daemon
drives in it (a goal, checked on the firmware's true pose) and publishes the simulated laser on
`<p>/laser`; a malformed `.map` is refused by the `pioneer-sim` process (its exit code)."""

from __future__ import annotations

import math
import queue
import subprocess
import sys
import time

from bridge.messages import Laser
from tests.conftest import MapWriter

from .inproc import run_inproc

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


def test_daemon_drives_to_a_goal_in_a_map_world_and_publishes_laser(map_file: MapWriter) -> None:
    url = f"sim://{map_file(MAP)}?seed=1&tcp=1&laser=1&time_scale={K:g}"
    scans: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    with run_inproc(url, scale=K) as ip:
        w = ip.w
        sub = w.session.declare_subscriber(
            "pioneer/t1/laser", lambda s: scans.put(s.payload.to_bytes())
        )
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
        x, y, _ = ip.true_pose()
    assert math.hypot(x - 2.5, y) < 0.6  # the firmware's true pose: at the goal
    assert x > 1.5


def test_pioneer_sim_refuses_a_malformed_map_with_its_line(map_file: MapWriter) -> None:
    mp = map_file(MAP.replace("-2000 -1500 8000 -1500", "-2000 -1500 x 0"), "bad")
    r = subprocess.run(
        [sys.executable, "-m", "sim_firmware", "-m", str(mp)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2 and r.stdout == ""
    assert f"{mp}:10: expected a line 'x1 y1 x2 y2' (mm)" in r.stderr
