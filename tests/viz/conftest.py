"""One emulator + daemon per test module (real subprocesses), shared by its tests."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.bridge.conftest import free_port
from tests.bridge.procs import Proc, Watcher, start_daemon, start_sim, watcher

SCALE = 2.0  # time scale: dead-man 0.5 simulated s = 0.25 s of wall time


@dataclass
class Robot:
    sim: Proc
    daemon: Proc
    w: Watcher
    endpoint: str
    tmp: Path

    def client_args(self) -> list[str]:
        return ["--name", "t1", "--connect", self.endpoint]

    def idle(self) -> None:
        """Back to a known state: no goal, e-stop clear, robot still."""
        self.w.put("cmd/estop", {"action": "clear"})
        self.w.put("cmd/stop")
        self.w.wait_for(
            lambda w: not w.status.estop and w.nav.state == "idle" and abs(w.odom.v) < 0.01,
            10,
            "robot idle",
        )


@pytest.fixture(scope="module")
def robot(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Robot]:
    tmp = tmp_path_factory.mktemp("robot")
    sim, url = start_sim(tmp, mode="pty", scale=SCALE)
    ep = f"tcp/127.0.0.1:{free_port()}"
    d = start_daemon(tmp, port=url, endpoint=ep, scale=SCALE)
    try:
        with watcher(ep, "pioneer/t1") as w:
            w.wait_for(
                lambda w: w.status.link == "connected" and "odom" in w.latest and "nav" in w.latest,
                20,
                "daemon connected to the emulator",
            )
            yield Robot(sim, d, w, ep, tmp)
    finally:
        d.stop()
        sim.stop()
