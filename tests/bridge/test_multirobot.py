"""Acceptance (real processes): two robots in one emulator (`-r` twice, ports P and P+1), one
daemon on each; both take a goal 3 m ahead and both reach it (true poses from the emulator).
The goals ask for 0.35 m: this hall's walls are 2.5-3.5 m off the path, and after 3 m the
estimate's honest error bound is 0.18-0.27 m (paced by real processes, it varies by run), which
the default 0.25 m does not always hold."""

from __future__ import annotations

import math
import re
from pathlib import Path

from sim_firmware.launch import PY, launch
from tests.conftest import MapWriter
from tests.firmware.test_multirobot import consecutive_free_ports

from .conftest import free_port
from .procs import Proc, start_daemon, watcher

K = 4.0
TOLERANCE = 0.35  # m (module docstring)
MAP = """2D-Map
NumLines: 2
Cairn: RobotHome 0 0 0 "" ICON "home"
LINES
-3000 3500 9000 3500
-3000 -2500 9000 -2500
"""


def test_two_daemons_two_robots_both_reach_their_goals(tmp_path: Path, map_file: MapWriter) -> None:
    mp = map_file(MAP, "hall")
    port = consecutive_free_ports(2)
    cmd = [PY, "-m", "sim_firmware", "-m", str(mp), "-p", str(port)]
    cmd += ["-r", "p3dx-sh:r1", "-r", "p3dx-sh:r2", "--time-scale", str(K)]
    sim = launch("sim", cmd, tmp_path / "sim.log")
    daemons: list[Proc] = []
    try:
        ready = sim.ready(20.0) or ""
        assert ready == f"TCP 127.0.0.1:{port} 127.0.0.1:{port + 1}", sim.text()
        eps = []
        for i in range(2):
            ep = f"tcp/127.0.0.1:{free_port()}"
            eps.append(ep)
            url = f"socket://127.0.0.1:{port + i}"
            daemons.append(start_daemon(tmp_path, port=url, endpoint=ep, scale=K, name=f"r{i + 1}"))
        with watcher(eps[0], "pioneer/r1") as w1, watcher(eps[1], "pioneer/r2") as w2:
            for w in (w1, w2):
                w.wait_for(lambda w: w.status.link == "connected" and "odom" in w.latest, 20)
            # each in its own odometry frame
            reps = [w1.goal(3.0, 0.0, TOLERANCE), w2.goal(3.0, 0.0, TOLERANCE)]
            assert all(r.accepted for r in reps)
            for w, r in zip((w1, w2), reps, strict=True):
                w.wait_for(
                    lambda w, r=r: w.nav.last_result is not None and w.nav.last_result.id == r.id,
                    90 / K + 20,
                    "goal ended",
                )
                assert w.nav.last_result is not None
                assert w.nav.last_result.outcome == "reached", w.nav.last_result
    finally:
        for d in daemons:
            d.stop()
        sim.stop()
    text = sim.text()
    pat = re.compile(r"TRUE_POSE t=\S+ x=(\S+) y=(\S+) .* robot=(r\d)")
    last = {name: (float(x), float(y)) for x, y, name in pat.findall(text)}
    # r1 started at home (0, 0), r2 one metre to its left (0, 1); goals 3 m ahead of each
    assert math.hypot(last["r1"][0] - 3.0, last["r1"][1]) < 0.7, last
    assert math.hypot(last["r2"][0] - 3.0, last["r2"][1] - 1.0) < 0.7, last
