"""A robot whose controller resets under a connected daemon (packet 0xFF / 0xFE,
docs/protocol.md §2.1): the daemon must treat it as link loss (as ARIA does), report it and resync.

The robot is the real emulator firmware (``sim_firmware.firmware.Firmware``) run on a raw pty in a
thread of the test, so the reset notice can be injected into its byte stream."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import pytest

from protocol import Packet, SyncReply, params_for
from sim_firmware.firmware import Firmware
from sim_firmware.launch import free_port
from sim_firmware.robot import SimRobot
from sim_firmware.transport import open_pty
from sim_firmware.world import load_world

from .procs import start_daemon, watcher


class PtyRobot:
    """Firmware on the master side of a pty; ``inject(b)`` writes raw bytes to the host."""

    def __init__(self) -> None:
        params = params_for("p3dx-sh")
        robot = SimRobot(load_world("empty"), params, seed=1)
        self.fw = Firmware(robot, params, SyncReply("pioneer-sim", "Pioneer", "p3dx-sh"))
        self.master, self.slave, self.path = open_pty()
        self._inject: list[bytes] = []
        self._lock = threading.Lock()
        self.stop = threading.Event()
        self.t0 = time.monotonic()
        self.th = threading.Thread(target=self._run, daemon=True)
        self.th.start()

    def inject(self, data: bytes) -> None:
        with self._lock:
            self._inject.append(data)

    def _run(self) -> None:
        while not self.stop.is_set():
            now = time.monotonic() - self.t0
            try:
                data = os.read(self.master, 4096)
            except BlockingIOError:
                data = b""
            if data:
                self.fw.receive_data(data, now)
            self.fw.advance(now)
            out = self.fw.data_to_send()
            with self._lock:
                out += b"".join(self._inject)
                self._inject.clear()
            if out:
                os.write(self.master, out)
            time.sleep(0.005)

    def close(self) -> None:
        self.stop.set()
        self.th.join(2)
        os.close(self.master)
        os.close(self.slave)


@pytest.mark.parametrize("pid", [0xFF, 0xFE])
def test_controller_reset_is_link_loss(tmp_path: Path, pid: int) -> None:
    robot = PtyRobot()
    ep = f"tcp/127.0.0.1:{free_port()}"
    d = start_daemon(tmp_path, port=robot.path, endpoint=ep, scale=1.0)
    try:
        with watcher(ep, "pioneer/t1") as w:
            w.wait_for(lambda w: w.status.link == "connected" and "odom" in w.latest, 20, "up")
            assert robot.fw.stats.sessions == 1
            n0 = len(w.history["status"])  # the statuses before this include the first connect
            robot.inject(Packet(pid, b"").to_bytes())
            w.wait_for(lambda w: w.status.errors.link_losses == 1, 5, "loss counted")
            lost = [s for s in w.history["status"][n0:] if s.link != "connected"]
            assert lost and "controller reset" in lost[0].link_detail, lost[:1]
            assert f"{pid:#04x}" in lost[0].link_detail
            w.wait_for(lambda w: w.status.link == "connected", 10, "resynced")
            assert robot.fw.stats.sessions == 2  # CLOSE, then a fresh SYNC0..2 + OPEN
        log = d.text()
        assert "controller reset" in log and "Traceback" not in log, log[-2000:]
    finally:
        d.stop()
        robot.close()
