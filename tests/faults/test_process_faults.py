"""Process faults: SIGTERM/SIGINT in every link state, a hung loop (systemd watchdog pings), and
SIGKILL (the firmware watchdog must stop the robot)."""

from __future__ import annotations

import contextlib
import math
import signal
import socket
import subprocess
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import pytest

from .harness import Rig, wait_for


def _signal_exit(rig: Rig, sig: int) -> float:
    d = rig.daemon
    assert d is not None
    t0 = time.monotonic()
    d.signal(sig)
    try:
        rc = d.p.wait(5)
    except subprocess.TimeoutExpired:
        pytest.fail(f"daemon did not exit within 5 s of {signal.Signals(sig).name}")
    dt = time.monotonic() - t0
    assert rc == 0, (rc, d.text()[-2000:])
    d.stop()
    return dt


def _drive(rig: Rig) -> None:
    rig.wait_connected()
    rig.goal(5.0, 5.5)
    rig.wait_nav(lambda m: m["state"] == "navigating" and (m["u"] or 0) > 0.1, 10, "driving")


# SIGTERM and SIGINT share one handler (bridge/cli.py): both are sent while driving (the state
# where a slow or unclean exit matters most), one each in the other link states
SIGNALS = {
    "syncing": (signal.SIGTERM,),
    "driving": (signal.SIGTERM, signal.SIGINT),
    "reconnecting": (signal.SIGINT,),
}


@pytest.mark.parametrize("state", ["syncing", "driving", "reconnecting"])
def test_sigterm_sigint_exit_fast_and_close(tmp_path: Path, state: str) -> None:
    rig = Rig(tmp_path, start_daemon=False)
    figures = []
    try:
        for sig in SIGNALS[state]:
            rig.ctl.robot(True)
            rig.start_daemon()
            if state == "syncing":
                rig.ctl.robot(False)  # the robot never answers: the daemon stays in sync
                rig.wait_status(lambda m: m["link"] == "connecting", 20, "syncing")
            elif state == "driving":
                _drive(rig)
            else:
                rig.wait_connected()
                rig.ctl.unplug(30.0)
                rig.wait_status(lambda m: m["link"] != "connected", 5, "link down")
            mark = rig.sim.mark()
            t_sig = time.monotonic()
            dt = _signal_exit(rig, sig)
            extra = ""
            if state == "driving":
                t_close, _ = rig.sim.wait_line(r"CLOSE at", 5, since=mark)
                t_rest = wait_for(partial(rig.robot_stopped_after, t_sig), 8, "robot at rest")
                extra = f", CLOSE after {t_close - t_sig:.2f} s, at rest {t_rest - t_sig:.2f} s"
                assert rig.sim.find(r"watchdog: no packet", mark) is None  # stopped by us
            if state == "reconnecting":
                rig.ctl.plug()  # cable back for the next round
                wait_for(lambda: not rig.ctl.stats()["unplugged"], 5, "replug")
            figures.append(f"{signal.Signals(sig).name} exit {dt:.2f} s{extra}")
            # prompt, not a speed target (the figure is printed; measured 0.1-0.3 s): well
            # inside systemd's stop timeout, and the robot was stopped by us (no watchdog)
            assert dt < 3.0, figures
    finally:
        print(f"\n{state}: " + "; ".join(figures))
        rig.close()


def test_hung_loop_stops_watchdog_pings(tmp_path: Path) -> None:
    sock_path = tmp_path / "notify"
    ns = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    ns.bind(str(sock_path))
    ns.settimeout(0.05)
    rig = Rig(
        tmp_path,
        start_daemon=False,
        tap=False,
        daemon_env={"NOTIFY_SOCKET": str(sock_path), "WATCHDOG_USEC": "1000000"},
    )
    got: list[tuple[float, str]] = []

    def pump(until: float, done: Callable[[], bool] = lambda: False) -> None:
        """Collect notify messages until `until` (or `done` says enough was seen)."""
        while time.monotonic() < until and not done():
            with contextlib.suppress(TimeoutError):
                got.append((time.monotonic(), ns.recv(4096).decode()))

    def pings() -> list[float]:
        return [t for t, m in got if "WATCHDOG=1" in m]

    try:
        d = rig.start_daemon()
        rig.wait_connected()
        healthy = time.monotonic()
        pump(healthy + 2.0, lambda: len(pings()) >= 3 and any("READY=1" in m for _, m in got))
        healthy = time.monotonic() - healthy
        assert any("READY=1" in m for _, m in got), got
        n_healthy = len(pings())
        assert n_healthy >= 3, got  # every WATCHDOG_USEC/2 = 0.5 s
        ns.setblocking(False)  # drain what was sent before the hang: it is not a hung ping
        with contextlib.suppress(BlockingIOError):
            while True:
                got.append((time.monotonic(), ns.recv(4096).decode()))
        ns.settimeout(0.05)
        mark = rig.sim.mark()
        t_stop = time.monotonic()
        d.signal(signal.SIGSTOP)  # the loop hangs
        got.clear()
        pump(t_stop + 2.5)  # the whole window: no ping may come while hung
        hung = pings()
        # ... and the robot is stopped by its firmware watchdog meanwhile
        t_wd, _ = rig.sim.wait_line(r"watchdog: no packet", 3, since=mark)
        d.signal(signal.SIGCONT)
        got.clear()
        t_cont = time.monotonic()
        pump(t_cont + 1.5, lambda: bool(pings()))
        resumed = pings()
        print(
            f"\nwatchdog pings: {n_healthy} in {healthy:.1f} s healthy, {len(hung)} in 2.5 s "
            f"hung, first after SIGCONT in {resumed[0] - t_cont if resumed else math.nan:.2f} s "
            "(within 1.5 s); firmware watchdog tripped "
            f"{t_wd - t_stop:.2f} s after the hang"
        )
        assert hung == []
        assert resumed
        assert t_wd - t_stop < 2.3
    finally:
        rig.close()
        ns.close()


def test_sigkill_firmware_watchdog_stops_robot(direct_rig: Rig) -> None:
    rig = direct_rig
    _drive(rig)
    assert rig.daemon is not None
    mark = rig.sim.mark()
    t_kill = time.monotonic()
    rig.daemon.signal(signal.SIGKILL)
    t_wd, _ = rig.sim.wait_line(r"watchdog: no packet", 5, since=mark)
    t_rest = wait_for(lambda: rig.robot_stopped_after(t_kill), 8, "robot at rest")
    print(
        f"\nSIGKILL: firmware watchdog tripped {t_wd - t_kill:.2f} s later, "
        f"robot at rest {t_rest - t_kill:.2f} s after the kill"
    )
    assert t_wd - t_kill < 2.3
    assert t_rest - t_kill < 3.0
