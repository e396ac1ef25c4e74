"""The daemon in this process over ``sim://`` (the firmware in-process behind pyserial's
``serial_for_url``), with a real Zenoh session watching: the daemon-logic path of the subprocess
acceptance tests without starting any process. One helper for every in-process daemon test
(test_inproc.py, test_outcomes.py, the in-process goals of test_e2e.py and test_laser_map.py)."""

from __future__ import annotations

import math
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from bridge.config import load_config
from bridge.loop import Daemon
from sim_firmware.launch import free_port

from .procs import Watcher, watcher

SIP_TIMEOUT = 3.0  # simulated s (the daemon's default is 1 s)


@dataclass
class InProc:
    daemon: Daemon
    thread: threading.Thread
    w: Watcher
    scale: float
    endpoint: str

    def wall(self, sim_seconds: float) -> float:
        return sim_seconds / self.scale

    @property
    def port(self) -> Any:
        """The open pyserial port (``sim://``: has ``.firmware``; ``faulty://``: ``.stats``)."""
        return self.daemon.link._port

    def true_pose(self) -> tuple[float, float, float]:
        """The emulator's ground truth (x, y, theta) of the in-process firmware (``sim://``)."""
        port = self.port
        assert port is not None and hasattr(port, "firmware"), port
        with port._lock:
            x, y, th = port.firmware.robot.true_pose
        return float(x), float(y), float(th)

    def true_distance(self, goal: tuple[float, float]) -> float:
        """True distance to ``goal`` once the robot stands still (as the odometry says)."""
        self.w.wait_for(
            lambda w: abs(w.odom.v) < 0.005 and abs(w.odom.w) < 0.01, 10, "robot stopped"
        )
        x, y, _ = self.true_pose()
        return math.hypot(x - goal[0], y - goal[1])


@contextmanager
def run_inproc(
    url: str,
    *,
    scale: float,
    name: str = "t1",
    cli: dict[str, dict[str, Any]] | None = None,
    connect_timeout: float = 20.0,
) -> Iterator[InProc]:
    """Run ``Daemon(cfg).run`` on a thread against ``url``; yields once it is connected and
    odometry flows; on exit stops it and checks the orderly shutdown (STOP, CLOSE, port closed)."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    over: dict[str, dict[str, Any]] = {
        "robot": {"port": url, "name": name},
        "zenoh": {"listen": [ep]},
        "loop": {"time_scale": scale},
        # the firmware thread, the daemon and the watcher share one GIL here: on a loaded box a
        # stall of 1 simulated s (0.2 s wall at scale 5) must not read as a lost link. Link
        # loss itself is tested with real processes (tests/faults, test_e2e.py)
        "link": {"sip_timeout": SIP_TIMEOUT},
    }
    for sec, fields in (cli or {}).items():
        over[sec] = {**over.get(sec, {}), **fields}
    d = Daemon(load_config(environ={}, cli=over))
    t = threading.Thread(target=d.run, name=f"daemon-{name}", daemon=True)
    t.start()
    try:
        with watcher(ep, f"pioneer/{name}") as w:
            w.wait_for(
                lambda w: w.status.link == "connected" and "odom" in w.latest,
                connect_timeout,
                "connected",
            )
            yield InProc(d, t, w, scale, ep)
    finally:
        d.stop_event.set()
        t.join(10)
    assert not t.is_alive()
    assert d.link.state == "disconnected" and d.link.detail == "shutdown"
