"""Link faults between a real emulator and a real daemon: unplug, power cycle, left-open robot,
corrupted line, silent robot side. Figures are printed (pytest -s) and asserted."""

from __future__ import annotations

import json
import math
import os
import re
import time
from pathlib import Path
from typing import Any

import pytest
import serial

from protocol import ClientConnection, ClientState, ServerConnection, SipReceived, SyncReply
from protocol.server import Closed, HandshakeReset
from sim_firmware.linetap import read_log
from sim_firmware.transport import open_pty

from .harness import Rig, wait_for

MOTION_IDS = {8, 11, 12, 13, 21, 32}  # MOVE VEL HEAD DHEAD RVEL VEL2 (§3.1)


def _no_traceback(rig: Rig) -> None:
    assert rig.daemon is not None
    text = rig.daemon.text()
    assert "Traceback" not in text and "Exception" not in text, text[-3000:]


def _unplug_mid_goal(rig: Rig, seconds: float, expect: str = "resumed") -> dict[str, float]:
    """Unplug mid-goal. `expect`: "resumed" (default nav.on_link_loss = "resume": the goal is
    paused while the cable is out and continues after the replug) or "link_lost" (ended)."""
    rig.wait_connected()
    gid = rig.goal(5.0, 5.5)["id"]
    rig.wait_nav(lambda m: m["state"] == "navigating" and (m["u"] or 0) > 0.1, 10, "driving")
    mark = rig.sim.mark()
    t_pull = time.monotonic()
    rig.ctl.unplug(seconds)
    t_down, _ = rig.wait_status(lambda m: m["link"] != "connected", 5, "link down")
    # the firmware watchdog trips (no packet for 2 s) and the pose freezes
    t_wd, _ = rig.sim.wait_line(r"watchdog: no packet", 5, since=mark)
    t_still = wait_for(lambda: rig.robot_stopped_after(t_pull), 8, "robot stopped")
    # the daemon keeps serving Zenoh while the cable is out
    info = rig.get("info")
    assert info and info["name"] == "faults", info
    n_status = len(rig.status)
    wait_for(lambda: len(rig.status) >= n_status + 5, 5, "status while unplugged")
    st = rig.last_status()
    assert st is not None
    if expect == "resumed":  # paused, never silently dropped, with the reason
        assert st["mode"] == "paused" and f"goal {gid} paused" in st["mode_detail"], st
        assert rig.nav[-1][1]["state"] == "paused" and rig.nav[-1][1]["goal"]["id"] == gid
    t_back = wait_for(lambda: not rig.ctl.stats()["unplugged"] and time.monotonic(), 15, "replug")
    t_up, _ = rig.wait_status(lambda m: m["link"] == "connected", 10, "link back up")
    if expect == "resumed":
        t_go, nav = rig.wait_nav(
            lambda m: m["state"] == "navigating" and (m["u"] or 0) > 0.1, 10, "driving again"
        )
        assert nav["goal"]["id"] == gid and nav["last_result"] is None, nav
        # every transition is logged (INFO); the log is a pipe read by a thread, which may
        # lag the Zenoh sample on a loaded box: wait for the lines
        assert rig.daemon is not None
        rig.daemon.wait_line(rf"goal {gid} paused: robot link lost", 5)
        rig.daemon.wait_line(rf"goal {gid} resumed after", 5)
        p0 = rig.true_poses()[-1]
        wait_for(
            lambda: math.dist(rig.true_poses()[-1][2:], p0[2:]) > 0.1, 10, "robot moving again"
        )
    else:
        _, nav = rig.wait_nav(lambda m: m["last_result"] is not None, 5, "goal result")
        res = nav["last_result"]
        assert res["outcome"] == expect and res["detail"], res  # ended with a reason
        assert rig.daemon is not None
        rig.daemon.wait_line(rf"goal {gid} {expect}: ", 5)
    _no_traceback(rig)
    fig = {
        "down": t_down - t_pull,
        "watchdog_trip": t_wd - t_pull,
        "pose_frozen": t_still - t_pull,
        "reconnect_after_replug": t_up - t_back,
    }
    if expect == "resumed":
        fig["driving_after_replug"] = t_go - t_back
    return fig


def _check(fig: dict[str, float], label: str) -> None:
    print(f"\n{label}: " + ", ".join(f"{k} {v:.2f} s" for k, v in fig.items()))
    assert fig["down"] < 0.5, fig
    assert fig["watchdog_trip"] < 2.3, fig  # 2 s watchdog + one physics/log step
    assert fig["pose_frozen"] < 3.0, fig  # trip + deceleration to rest
    assert fig["reconnect_after_replug"] < 2.0, fig


@pytest.mark.soak
def test_long_unplug_pty(rig: Rig) -> None:
    """Backoff must not push the reconnect past 2 s even after a long outage."""
    _check(_unplug_mid_goal(rig, 12.0), "pty unplug 12 s")


def test_long_unplug_default_backoff(rig: Rig) -> None:
    """The pty unplug mid-goal, in real seconds (time scale 1): the firmware's 2 s watchdog
    stops the robot, the goal is paused and resumed. 8 s with the daemon's default backoff: the
    absent device path is polled (stat every 0.2 s), so the reconnect follows the replug within
    2 s whatever the outage length (a 3 s unplug, once a test of its own, takes the same path)."""
    _check(_unplug_mid_goal(rig, 8.0), "pty unplug 8 s, default backoff cap")


def test_unplug_mid_goal_tcp(tmp_path: Path) -> None:
    rig = Rig(tmp_path, tcp=True)
    try:
        _check(_unplug_mid_goal(rig, 3.0), "tcp unplug 3 s")
    finally:
        rig.close()


def test_unplug_mid_goal_end_mode(tmp_path: Path) -> None:
    """nav.on_link_loss = "end": the goal ends at once with reason link_lost. (The unplug's
    figures, link down, watchdog, pose frozen, reconnect, do not depend on nav.on_link_loss:
    test_long_unplug_default_backoff and test_unplug_mid_goal_tcp assert them.)"""
    rig = Rig(tmp_path, daemon_env={"PIONEER_BRIDGE_NAV_ON_LINK_LOSS": "end"})
    try:
        rig.wait_connected()
        gid = rig.goal(5.0, 5.5)["id"]
        rig.wait_nav(lambda m: m["state"] == "navigating" and (m["u"] or 0) > 0.1, 10, "driving")
        rig.ctl.unplug(30.0)  # plugged back below, once the goal has ended
        rig.wait_status(lambda m: m["link"] != "connected", 5, "link down")
        _, nav = rig.wait_nav(lambda m: m["last_result"] is not None, 5, "goal result")
        res = nav["last_result"]
        print(f"\npty unplug, on_link_loss end: {res['outcome']}: {res['detail']!r}")
        assert res["id"] == gid and res["outcome"] == "link_lost", res
        assert res["detail"] and "robot link lost" in res["detail"], res  # with its reason
        assert rig.daemon is not None
        rig.daemon.wait_line(rf"goal {gid} link_lost: ", 5)  # the log pipe may lag the sample
        rig.ctl.plug()
        rig.wait_connected(10)
        assert rig.nav[-1][1]["state"] == "idle"  # ended, not resumed after the replug
        _no_traceback(rig)
    finally:
        rig.close()


def test_unplug_longer_than_resume_within(tmp_path: Path) -> None:
    """The paused goal ends (link_lost) when the link is not back within nav.resume_within."""
    rig = Rig(tmp_path, daemon_env={"PIONEER_BRIDGE_NAV_RESUME_WITHIN": "3"})
    try:
        rig.wait_connected()
        gid = rig.goal(5.0, 5.5)["id"]
        rig.wait_nav(lambda m: m["state"] == "navigating" and (m["u"] or 0) > 0.1, 10, "driving")
        rig.ctl.unplug(30.0)  # plugged back below, once the goal has ended
        t_down, _ = rig.wait_status(lambda m: m["mode"] == "paused", 5, "goal paused")
        t_end, nav = rig.wait_nav(lambda m: m["last_result"] is not None, 8, "goal ended")
        res = nav["last_result"]
        print(f"\npaused goal ended {t_end - t_down:.2f} s after the pause: {res['detail']!r}")
        assert res["id"] == gid and res["outcome"] == "link_lost", res
        assert "not back within 3 s" in res["detail"] and 2.5 < t_end - t_down < 4.5
        assert rig.daemon is not None
        rig.daemon.wait_line(rf"goal {gid} link_lost: link not back within 3 s", 5)
        rig.ctl.plug()
        rig.wait_connected(15)
        assert rig.nav[-1][1]["state"] == "idle"  # not resumed after the replug
        _no_traceback(rig)
    finally:
        rig.close()


def test_power_cycle_mid_goal_ends_with_odometry_reset(tmp_path: Path) -> None:
    """Robot power-cycled while a goal is paused: odometry restarts at 0, so the goal is ended
    (odometry_reset) rather than resumed blindly in a frame that no longer exists."""
    rig = Rig(tmp_path)
    try:
        rig.wait_connected()
        gid = rig.goal(5.0, 5.5)["id"]
        rig.wait_nav(
            lambda m: m["state"] == "navigating" and math.hypot(*m["pose"][:2]) > 0.3,
            20,
            "0.3 m along",
        )
        rig.restart_sim()  # power cycle: the tap follows the new emulator on the same link
        rig.wait_status(lambda m: m["mode"] == "paused", 5, "goal paused")
        _, nav = rig.wait_nav(lambda m: m["last_result"] is not None, 20, "goal ended")
        res = nav["last_result"]
        print(f"\npower cycle mid-goal: {res['outcome']}: {res['detail']!r}")
        assert res["id"] == gid and res["outcome"] == "odometry_reset", res
        assert "(0, 0, 0)" in res["detail"], res
        assert rig.daemon is not None
        rig.daemon.wait_line(rf"goal {gid} odometry_reset: odometry restarted", 5)
        st = rig.wait_connected(5)
        assert st["mode"] == "idle" and rig.nav[-1][1]["state"] == "idle"
        _no_traceback(rig)
    finally:
        rig.close()


def test_power_cycle_and_left_open(tmp_path: Path) -> None:
    """An earlier session crashed leaving the robot open (no CLOSE); later the robot is
    power-cycled under a running daemon. Both times the daemon syncs again by itself."""
    rig = Rig(tmp_path, start_daemon=False)
    try:
        port = serial.Serial(rig.port, 9600, timeout=0.05)
        c = ClientConnection(enable_motors=True, sonar=True)
        c.start(time.monotonic())
        sips = 0
        deadline = time.monotonic() + 10
        while sips < 3 and time.monotonic() < deadline:
            port.write(c.data_to_send())
            for ev in c.receive_data(port.read(512), time.monotonic()):
                sips += isinstance(ev, SipReceived)
        assert c.state is ClientState.CONNECTED and sips >= 3
        port.close()  # "crash": no CLOSE sent; the robot is still open and sending SIPs
        rig.start_daemon()
        rig.wait_connected(20)
        rig.sim.wait_line(r"CLOSE at", 10)  # the daemon closed the stale session first
        mark = rig.sim.mark()
        rig.restart_sim()  # power cycle under the running daemon
        t_restart = time.monotonic()
        rig.wait_status(lambda m: m["link"] != "connected", 5, "link lost on power cycle")
        t_up, _ = rig.wait_status(lambda m: m["link"] == "connected", 15, "resynced")
        print(f"\npower cycle: resynced {t_up - t_restart:.2f} s after the emulator restarted")
        assert rig.sim.find(r"OPEN at", mark) is None  # old process; new one:
        rig.sim.wait_line(r"OPEN at", 5)
        _no_traceback(rig)
    finally:
        rig.close()


def test_corrupted_line_then_silence(rig: Rig) -> None:
    rig.wait_connected()
    rig.goal(5.0, 5.5)
    rig.wait_nav(lambda m: m["state"] == "navigating", 10, "navigating")
    before = rig.last_status()
    assert before is not None
    mix = {
        "checksum": 0.1,
        "garbage": 0.05,
        "bitflip": 0.03,
        "truncate": 0.03,
        "duplicate": 0.05,
        "delay_p": 0.05,
        "delay_extra": 0.05,
    }
    rig.ctl.set("r2h", **mix)
    rig.ctl.set("h2r", checksum=0.1, garbage=0.02)
    p0 = rig.true_poses()[-1]
    t0 = time.monotonic()
    e0 = before["errors"]

    def corrupted_long_enough() -> dict[str, Any] | None:
        # >= 4 s of corruption, and the counter has seen it (10 % of ~10 SIPs/s: waiting on the
        # count, not a fixed time, keeps this deterministic where a 4 s window is binomial)
        st = rig.last_status()
        if st is None or time.monotonic() - t0 < 4.0:
            return None
        return st if st["errors"]["bad_checksum"] > e0["bad_checksum"] + 3 else None

    st = wait_for(corrupted_long_enough, 30, "4 s of corrupted line and > 3 bad checksums")
    e1 = st["errors"]
    print(f"\ncorrupted line: errors {e0} -> {e1}, link {st['link']}, mode {st['mode']}")
    assert e1["bad_checksum"] > e0["bad_checksum"] + 3
    assert e1["junk_bytes"] > e0["junk_bytes"]
    losses = e1["link_losses"] - e0["link_losses"]
    p1 = rig.true_poses()[-1]
    moved = ((p1[2] - p0[2]) ** 2 + (p1[3] - p0[3]) ** 2) ** 0.5
    assert moved > 0.5, (p0, p1, losses)  # control continued on the valid SIPs
    assert losses == 0, e1
    _no_traceback(rig)

    # valid SIPs stop (robot->host all dropped): motion commands must stop within 1 s
    rig.ctl.clear()
    t_silence = time.monotonic()
    rig.ctl.set("r2h", drop=1.0)
    rig.wait_status(lambda m: m["link"] != "connected", 3, "SIP timeout")
    t_rest = wait_for(lambda: rig.robot_stopped_after(t_silence), 10, "robot at rest")
    rows = read_log(str(rig.tmp / "packets.csv"))
    motion = [r for r in rows if r["dir"] == "h2r" and r["id"] in MOTION_IDS]
    last_motion = max(r["t_first"] for r in motion) - t_silence
    wd = rig.sim.find(r"watchdog: no packet")
    print(
        f"silence: last motion command {last_motion:.2f} s after SIPs stopped; robot at rest "
        f"{t_rest - t_silence:.2f} s after; firmware watchdog tripped: {wd is not None}; "
        f"closed: {rig.sim.find(r'CLOSE at') is not None}"
    )
    assert last_motion < 1.0
    # never drives blind: stopped no later than the firmware watchdog would have (2 s + decel).
    # (Before bridge 7917396 the re-sync SYNC0s, PULSEs to an open robot, fed its watchdog.)
    assert t_rest - t_silence < 2.5


def test_silent_robot_backoff_and_cpu(tmp_path: Path) -> None:
    """A robot that never answers sync: clear log + status, retries with backoff, no busy loop."""
    rig = Rig(tmp_path, start_daemon=False, daemon_env={"PIONEER_BRIDGE_HANDSHAKE_TIMEOUT": "0.3"})
    try:
        rig.ctl.robot(False)
        d = rig.start_daemon()
        rig.wait_status(lambda m: m["link"] != "connected", 20, "first status")
        t0, c0 = time.monotonic(), _cpu_seconds(d.pid)
        # ClientConnection gives up after max_attempts (8) x handshake_timeout (0.3 s here)
        rig.wait_status(
            lambda m: m["errors"]["handshake_failures"] >= 1, 20, "handshake failure in status"
        )
        t_fail = time.monotonic()
        mark = rig.status[-1][0]
        wait_for(lambda: time.monotonic() - t_fail > 2.0, 5, "2 s after the failure")
        cpu = (_cpu_seconds(d.pid) - c0) / (time.monotonic() - t0)
        fail_line = d.wait_line(r"handshake failed", 5)[1]
        details = {m["link_detail"] for t, m in rig.status if t >= mark}
        print(
            f"\nsilent robot: CPU {cpu * 100:.1f} % over {time.monotonic() - t0:.1f} s; "
            f"failure after {t_fail - t0:.1f} s; log {fail_line.split(': ', 1)[-1]!r}; "
            f"status details {sorted(details)}"
        )
        assert cpu < 0.15
        assert any("handshake failed" in x or "no reply" in x for x in details), details
        rig.ctl.robot(True)
        rig.wait_connected(15)
        _no_traceback(rig)
    finally:
        rig.close()


class _OddRobot:
    """A robot on a raw pty that answers the sync with `identity` (and nothing else)."""

    def __init__(self, tmp_path: Path, identity: SyncReply) -> None:
        import threading

        self.link = tmp_path / "odd-robot"
        self.master, self.slave, _ = open_pty(str(self.link))  # the emulator's pty set-up
        self.stop = threading.Event()
        self.closes = 0  # CLOSE commands received (one per refused attempt)
        self.srv = ServerConnection(identity)
        self.th = threading.Thread(target=self._run, daemon=True)
        self.th.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            try:
                data = os.read(self.master, 512)
            except BlockingIOError:
                time.sleep(0.01)
                continue
            for ev in self.srv.receive_data(data, time.monotonic()):
                self.closes += isinstance(ev, Closed | HandshakeReset)
            out = self.srv.data_to_send()
            if out:
                os.write(self.master, out)

    def close(self) -> None:
        self.stop.set()
        self.th.join(2)
        os.close(self.master)
        os.close(self.slave)


@pytest.mark.parametrize(
    ("identity", "reason", "backoff"),
    [
        (("Zorg", "Hovercraft", "zx-81"), r"unknown robot class 'Hovercraft'", True),
        (
            ("Zorg", "Pioneer", "zx-81"),
            r"unknown robot subclass 'zx-81' \(known: .*p3dx-sh.*\); "
            r"set robot.model to override",
            False,
        ),
    ],
)
def test_unknown_identity(
    tmp_path: Path, identity: tuple[str, str, str], reason: str, backoff: bool
) -> None:
    """A robot that answers SYNC2 with an unknown class/subclass is refused (CLOSE, status
    link "refused" with the reason), retried with backoff, no busy loop. (The retry path is the
    same whatever the reason: its 5 s backoff and CPU window is watched for the first case.)"""
    rig = Rig(tmp_path, start_daemon=False, tap=False)
    robot = _OddRobot(tmp_path, SyncReply(*identity))
    try:
        rig.port = str(robot.link)
        d = rig.start_daemon()
        hit = d.wait_line(reason, 20)
        print(f"\nunknown identity: daemon log {hit[1].split(': ', 1)[-1]!r}")
        _, st = rig.wait_status(lambda m: m["link"] == "refused", 10, "status refused")
        print(f"status: link {st['link']}: {st['link_detail']!r}, robot {st['robot']}")
        assert re.search(reason, st["link_detail"]), st
        assert st["robot"]["subclass"] == "zx-81" and st["mode"] == "idle"
        t0, c0, n0 = time.monotonic(), _cpu_seconds(d.pid), robot.closes
        assert n0 >= 1  # refused with CLOSE
        if backoff:
            wait_for(lambda: time.monotonic() - t0 > 5.0, 8, "5 s of refusals")
            cpu = (_cpu_seconds(d.pid) - c0) / (time.monotonic() - t0)
            attempts = robot.closes - n0
            print(f"refusals in 5 s: {attempts}, CPU {cpu * 100:.1f} %")
            assert 1 <= attempts <= 6, attempts  # exponential backoff 0.4, 0.8, 1.6, 3.2 s ...
            assert cpu < 0.15
        assert rig.get("goal", json.dumps({"x": 1, "y": 0}))["accepted"] is False
        _no_traceback(rig)
    finally:
        rig.close()
        robot.close()


def test_unknown_identity_forced_model(tmp_path: Path) -> None:
    """robot.model forces a geometry: the odd robot is accepted, with a warning."""
    rig = Rig(tmp_path, start_daemon=False, tap=False)
    robot = _OddRobot(tmp_path, SyncReply("Zorg", "Hovercraft", "zx-81"))
    try:
        rig.port = str(robot.link)
        d = rig.start_daemon(env={"PIONEER_BRIDGE_ROBOT_MODEL": "p3dx-sh"})
        hit = d.wait_line(r"using p3dx-sh geometry \(robot.model\)", 20)
        print(f"\nforced model: {hit[1].split(': ', 1)[-1]!r}")
        assert "WARNING" in hit[1] and "zx-81" in hit[1], hit
        _, st = rig.wait_status(lambda m: m["link"] == "connected", 10, "connected (forced)")
        assert st["robot"]["subclass"] == "zx-81"
        _no_traceback(rig)
    finally:
        rig.close()
        robot.close()


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
