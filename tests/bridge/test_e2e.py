"""Acceptance: emulator subprocess (pty or TCP) + daemon subprocess + a separate Zenoh session.

Time-scaled (K simulated seconds per wall second): waits are computed in simulated seconds and
converted, with generous margins; never fixed sleeps for synchronisation.
"""

from __future__ import annotations

import itertools
import logging
import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from sim_firmware.launch import free_port

from .inproc import InProc, run_inproc
from .procs import Proc, Watcher, start_daemon, start_sim, true_poses, watcher

K = 5.0  # time scale for most tests
K_GOAL = 5.0  # higher scales amplify scheduler jitter of a loaded CI box


@dataclass
class Rig:
    sim: Proc
    daemon: Proc
    w: Watcher
    scale: float
    tmp: Path
    endpoint: str

    def wall(self, sim_seconds: float) -> float:
        return sim_seconds / self.scale


@pytest.fixture
def rig_factory(tmp_path: Path) -> Iterator[object]:
    made: list[tuple[Proc, Proc, object]] = []

    def make(
        mode: str,
        scale: float = K,
        env: dict[str, str] | None = None,
        sim_extra: tuple[str, ...] = (),
        rate: float = 10.0,
        daemon_scale: float | None = None,
    ) -> Rig:
        sim, url = start_sim(tmp_path, mode=mode, scale=scale, extra=sim_extra)
        ep = f"tcp/127.0.0.1:{free_port()}"
        d = start_daemon(
            tmp_path, port=url, endpoint=ep, scale=daemon_scale or scale, env=env, rate=rate
        )
        cm = watcher(ep, "pioneer/t1")
        w = cm.__enter__()
        made.append((sim, d, cm))
        rig = Rig(sim, d, w, scale, tmp_path, ep)
        try:
            w.wait_for(
                lambda w: w.status.link == "connected" and "odom" in w.latest,
                timeout=20,
                what="daemon connected to the emulator",
            )
        except AssertionError:
            print(d.text(), sim.text()[-3000:], sep="\n----\n")
            raise
        return rig

    yield make
    for sim, d, cm in made:
        d.stop(timeout=5)
        cm.__exit__(None, None, None)  # type: ignore[attr-defined]
        sim.stop(timeout=5)


def _drive(rig: Rig, v: float, w: float, sim_seconds: float) -> None:
    """Publish teleop at ~10 Hz (simulated) for a while."""
    end = time.monotonic() + rig.wall(sim_seconds)
    while time.monotonic() < end:
        rig.w.put("cmd/vel", {"v": v, "w": w})
        rig.w.pump()
        time.sleep(rig.wall(0.1))


def test_telemetry_rate_info_and_sd_notify(rig_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    sock_path = str(tmp_path / "notify.sock")
    srv = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    srv.bind(sock_path)
    srv.settimeout(10)
    env = {"NOTIFY_SOCKET": sock_path, "WATCHDOG_USEC": "400000"}  # ping every 0.2 s wall
    # firmware-style sonar (a few readings per SIP) and UART pacing at 9600 baud
    extra = ("--sonar-schedule", "firmware", "--baud", "9600")
    rig: Rig = rig_factory("pty", env=env, sim_extra=extra)
    w = rig.w
    msgs = []
    while not any(m.startswith(b"READY=1") for m in msgs) or b"WATCHDOG=1" not in msgs:
        msgs.append(srv.recv(4096))
    srv.close()

    # rate measured on the daemon's own (simulated) clock: count / span of status stamps
    w.pump()
    start = {k: w.counts[k] for k in w.counts}
    t0 = w.status.t
    w.wait_for(lambda w: w.status.t - t0 >= 10.0, timeout=rig.wall(10) * 3 + 5, what="10 s")
    span = w.status.t - t0
    rates = {k: (w.counts[k] - start[k]) / span for k in w.counts}
    assert all(8.5 <= r <= 11.5 for r in rates.values()), rates
    st = w.status
    assert st.robot is not None and st.robot.subclass == "p3dx-sh"
    assert st.motors_enabled and st.sonar_enabled and st.mode == "idle" and not st.estop
    assert st.battery_v is not None and 10.0 < st.battery_v < 15.0
    assert 8.0 <= st.loop.rate_hz <= 12.0 and st.loop.target_hz == 10.0
    assert st.errors.bad_checksum == 0 and st.errors.link_losses == 0
    assert st.loop.sip_age_ms < 50.0  # ticks follow the newest SIP closely
    assert st.baud == 38400  # CONFIGpac AUTOBAUD == 2 on a serial link: switched up (§2.6)
    sonar = w.latest["sonar"]
    assert len(sonar.ranges) == len(sonar.poses) == len(sonar.stamps) == 16
    assert all(0.0 < r <= sonar.max_range for r in sonar.ranges)
    assert all(s >= 0.0 for s in sonar.stamps)  # the ring got every sonar from partial SIPs
    assert len(set(sonar.stamps)) > 1  # ... and they really came a few at a time
    from bridge.messages import Info

    replies = list(w.session.get("pioneer/t1/info", timeout=5.0))
    info = Info.model_validate_json(replies[0].ok.payload.to_bytes())
    assert info.schema_version == "1.4" and info.robot_params == "p3dx-sh"
    assert info.keys["goal"] == "pioneer/t1/goal"
    assert info.odometry is not None and info.odometry.learned is not None  # connected: fused
    alive = [r.ok for r in w.session.liveliness().get("pioneer/t1/alive", timeout=2.0) if r.ok]
    assert len(alive) == 1


@pytest.mark.parametrize("mode", ["pty", "tcp"])
def test_teleop_deadman_and_estop(rig_factory, mode: str) -> None:  # type: ignore[no-untyped-def]
    rig: Rig = rig_factory(mode)
    w = rig.w
    x0 = w.odom.x
    _drive(rig, 0.3, 0.0, 3.0)
    w.wait_for(lambda w: w.odom.v > 0.2 and w.status.mode == "teleop", rig.wall(2) + 5, "moving")
    assert w.odom.x > x0 + 0.2
    # dead-man: no more commands -> idle and stopped within 0.5 s + decel
    w.wait_for(lambda w: w.status.mode == "idle", rig.wall(1.0) + 3, "dead-man")
    w.wait_for(lambda w: abs(w.odom.v) < 0.01, rig.wall(3.0) + 3, "robot stopped")

    w.put("cmd/estop", {"action": "engage"})
    w.wait_for(lambda w: w.status.estop and w.status.mode == "estop", 5, "e-stop")
    _drive(rig, 0.3, 0.0, 1.5)
    w.pump()
    assert abs(w.odom.v) < 0.01 and w.status.mode == "estop"  # latched: teleop ignored
    rep = w.goal(1.0, 0.0)
    assert not rep.accepted and "e-stop" in (rep.reason or "")
    w.put("cmd/estop", {"action": "clear"})
    w.wait_for(lambda w: w.status.mode == "idle" and not w.status.estop, 5, "cleared")
    rep = w.goal(0.5, 0.0)
    assert rep.accepted and rep.id
    w.put("cmd/stop")
    w.wait_for(lambda w: w.status.mode == "stopped", 5, "stopped")
    assert w.status.baud == (38400 if mode == "pty" else None)
    assert "watchdog:" not in rig.sim.text()  # keep-alive: the firmware watchdog never fired
    w.wait_for(
        lambda w: w.nav.last_result is not None and w.nav.last_result.id == rep.id,
        5,
        "goal cancelled",
    )
    assert w.nav.last_result.outcome == "cancelled"  # type: ignore[union-attr]


def test_signal_stops_and_closes(rig_factory) -> None:  # type: ignore[no-untyped-def]
    """SIGTERM over the emulator's TCP mode. (SIGTERM and SIGINT over a pty, driving, syncing and
    reconnecting, with CLOSE and the robot at rest: tests/faults/test_process_faults.py.)"""
    sig = signal.SIGTERM
    rig: Rig = rig_factory("tcp")
    w = rig.w
    _drive(rig, 3.0, 0.0, 2.0)  # asks far above limits.max_v = 0.5 m/s
    w.wait_for(lambda w: w.odom.v > 0.3, 5, "moving")
    vmax = max(o.v for o in w.history["odom"])
    assert 0.3 < vmax <= 0.5 + 0.02  # speed limit applied last, whatever the source
    t0 = time.monotonic()
    rc = rig.daemon.stop(sig, timeout=5)
    elapsed = time.monotonic() - t0
    assert rc == 0, rig.daemon.text()
    assert elapsed < 3.0, elapsed  # prompt (measured 0.1-0.3 s; a loaded box stalls it)
    # emulator: CLOSE logged, and the true pose stops changing after it
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        log = rig.sim.text()
        if "CLOSE at" in log:
            after = true_poses(log[log.rindex("CLOSE at") :])
            if len(after) >= 3:
                break
        time.sleep(0.05)
    assert "CLOSE at" in log, log[-2000:]
    xs = [(x, y) for _, x, y in after[1:]]  # the first one may still be decelerating
    moves = [abs(a[0] - b[0]) + abs(a[1] - b[1]) for a, b in itertools.pairwise(xs)]
    assert moves and max(moves) < 1e-3, after


def test_link_loss_reconnects(rig_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    # the daemon opens the stable link: the replugged pty is a new one, and its /dev/pts number
    # need not be the old one's (another process may have taken that meanwhile)
    link = str(tmp_path / "robot")
    rig: Rig = rig_factory("pty", sim_extra=("--unplug-seconds", "1", "--link", link))
    assert f"pioneer-bridge on {link}," in rig.daemon.text()
    w = rig.w
    os.kill(rig.sim.popen.pid, signal.SIGUSR1)
    w.wait_for(lambda w: w.status.link != "connected", 10, "link lost")
    w.wait_for(
        lambda w: w.status.link == "connected" and w.status.errors.link_losses >= 1,
        20,
        "reconnected",
    )
    n = w.counts["odom"]  # goals need a SIP of the new connection (odom is published from it)
    w.wait_for(lambda w: w.counts["odom"] > n, 10, "odometry after the reconnect")
    assert rig.daemon.popen.poll() is None  # same process
    rep = w.goal(0.5, 0.0)
    assert rep.accepted


def test_run_rejects_bad_config(tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "bridge", "run", "--rate", "100", "--port", "x"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2
    assert "loop.rate" in r.stderr and "<= 50" in r.stderr


def test_goal_and_monitor_cli() -> None:
    """The CLIs' output and exit codes (real subprocesses) against the daemon in this process
    (over sim://: the daemon's own process boundary is not what this tests)."""
    with run_inproc(f"sim://office?seed=1&time_scale={K:g}", scale=K) as ip:
        _goal_and_monitor_cli(ip)


def _goal_and_monitor_cli(rig: InProc) -> None:
    ep = ["--connect", rig.endpoint, "--name", "t1"]
    r = subprocess.run(
        [sys.executable, "-m", "bridge.monitor", *ep, "--once"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 0, r.stderr
    assert "link     connected" in r.stdout and " 15   90 " in r.stdout  # sonar 15 at +90 deg
    # a short goal down the corridor: followed to the end, exit 0 when reached
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "bridge.goal_cli",
            "1.5",
            "0",
            "--tolerance",
            "0.3",
            *ep,
            "--wait",
            "60",
        ],
        capture_output=True,
        text=True,
        timeout=90,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "accepted" in r.stdout and "reached" in r.stdout
    rig.w.put("cmd/estop", {"action": "engage"})
    rig.w.wait_for(lambda w: w.status.estop, 5, "e-stop")
    r = subprocess.run(
        [sys.executable, "-m", "bridge.goal_cli", "2", "0", *ep],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2 and "rejected" in r.stderr
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "bridge.goal_cli",
            "2",
            "0",
            "--connect",
            rig.endpoint,
            "--name",
            "nobody",
        ],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 3


def test_restart_after_kill_meets_open_robot(rig_factory) -> None:  # type: ignore[no-untyped-def]
    """SIGKILL leaves the robot open (no CLOSE); the next daemon must still connect (§2.2)."""
    rig: Rig = rig_factory("pty")
    url = rig.daemon.text().split(" on ", 1)[1].split(",", 1)[0]
    rig.daemon.stop(sig=9)
    ep = f"tcp/127.0.0.1:{free_port()}"
    d2 = start_daemon(rig.tmp, port=url, endpoint=ep, scale=rig.scale, name="t2")
    try:
        from .procs import watcher as _watcher

        with _watcher(ep, "pioneer/t2") as w2:
            w2.wait_for(
                lambda w: w.status.link == "connected" and "odom" in w.latest,
                20,
                "second daemon connected",
            )
            assert w2.goal(0.5, 0.0).accepted
    finally:
        assert d2.stop() == 0


def test_demo_reaches_goal_and_writes_table(tmp_path: Path) -> None:
    """`pioneer-bridge demo`: emulator on a pty + daemon subprocess + goal over Zenoh."""
    out = tmp_path / "demo-output"
    r = subprocess.run(
        [sys.executable, "-m", "bridge", "demo", "--out", str(out), "--time-scale", str(K_GOAL)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    # arrived (reached, or reached_uncertain with the estimated error: see test_outcomes)
    assert re.search(r"goal g1: reached(_uncertain)? \(estimate ", r.stdout), r.stdout[-2000:]
    assert "Traveled Distance" in r.stdout
    # planned mode with the office world given as a map: goal by its Cairn name, and the
    # daemon's planned path and occupancy grid reached the report (and Fig. 10)
    assert "sending goal 'Goal1' = (5, 5.5)" in r.stdout
    assert re.search(r"planned navigation: \d+ path\(s\) for the goal", r.stdout), r.stdout
    assert "occupancy grid (map+sonar)" in r.stdout
    for name in ("fig8_energy.png", "fig9_states.png", "fig10_path.png", "table_i.txt"):
        assert (out / name).stat().st_size > 0, name
    from bridge.record import read_mcap  # the demo's recording beside the PNGs, read back

    rec, counts = read_mcap(out / "demo.mcap")
    # /tf: odom -> base_link per odom, and map -> odom per nav sample (MCL on the map)
    assert counts["/raw/odom"] < counts["/tf"] <= counts["/raw/odom"] + counts["/raw/nav"]
    assert counts["/raw/odom"] > 100 and len(rec.truth) > 100
    # planned mode: the grid and the paths are in the recording too (`pioneer-bridge plot`)
    assert rec.grid is not None and rec.grid.source == "map+sonar" and rec.plans(None)


def test_time_scale_mismatch_is_reported(caplog: pytest.LogCaptureFixture) -> None:
    """Robot at time scale 2, daemon at 4 (in this process: the warning is daemon logic)."""
    caplog.set_level(logging.WARNING, logger="bridge.loop")
    with run_inproc("sim://office?seed=1&time_scale=2", scale=4.0) as ip:
        ip.w.wait_for(
            lambda _: any("does --time-scale" in r.getMessage() for r in caplog.records),
            15,
            "time-scale warning",
        )
    assert any("does --time-scale 4 match" in r.getMessage() for r in caplog.records)


# a load test (it overloads the daemon on purpose): beside other workers the firmware thread
# at 50x starved the daemon's thread for seconds; its shutdown outlived the 10 s join (1 run)
@pytest.mark.serial
def test_an_overrun_is_logged_with_what_the_cycle_took(caplog: pytest.LogCaptureFixture) -> None:
    """50 Hz at 50x real time is a 0.4 ms period: cycles overrun. Each overrun is counted in
    status and the first is logged with how late the tick was and what its cycle took."""
    caplog.set_level(logging.WARNING, logger="bridge.loop")
    url = "sim://office?seed=1&time_scale=50&sip_period=0.02"
    with run_inproc(url, scale=50.0, cli={"loop": {"rate": 50.0}}) as ip:
        ip.w.wait_for(
            lambda _: any("loop overrun #" in r.getMessage() for r in caplog.records),
            15,
            "overrun warning",
        )
        ip.w.wait_for(lambda w: w.status.loop.overruns >= 1, 15, "overruns in status")
    recs = [r for r in caplog.records if "loop overrun #" in r.getMessage()]
    assert "its cycle took" in recs[0].getMessage()
    assert "(period 20 ms, simulated time x50)" in recs[0].getMessage()
    # at most one per 10 simulated s: 0.2 s of wall time apart at x50
    assert all(b.created - a.created > 0.18 for a, b in itertools.pairwise(recs))


@pytest.mark.parametrize("rate", [10.0, 50.0])
def test_status_loop_rate_matches_target(rig_factory, rate: float) -> None:  # type: ignore[no-untyped-def]
    """In real seconds (time scale 1): status.loop.rate_hz (the daemon's own measurement) within
    +-10 % of loop.rate, every sample over 3 s, and it agrees with the rate status samples really
    arrive at; every telemetry key comes at loop.rate (counted on the daemon's clock), and the
    50 Hz loop keeps up (overruns)."""
    rig: Rig = rig_factory("pty", scale=1.0, rate=rate)
    w = rig.w
    w.wait_for(lambda w: w.status.loop.cycles > 2 * rate, 10, "1 s of cycles")
    w.pump()
    n0, t0 = len(w.history["status"]), w.status.t
    start = dict(w.counts)
    w.wait_for(lambda w: w.status.t - t0 >= 3.0, 10, "3 s")
    window = w.history["status"][n0:]
    readings = [s.loop.rate_hz for s in window]
    arrived = len(window) / (window[-1].t - t0)
    span = w.status.t - t0
    rates = {k: (w.counts[k] - start[k]) / span for k in w.counts}
    print(f"\n{rate:g} Hz: rate_hz {min(readings):.2f}..{max(readings):.2f}, arrived {arrived:.2f}")
    assert all(0.9 * rate <= r <= 1.1 * rate for r in readings), (min(readings), max(readings))
    assert 0.9 * rate <= arrived <= 1.1 * rate
    assert all(0.88 * rate <= r <= 1.12 * rate for r in rates.values()), rates
    assert w.status.loop.target_hz == rate and w.status.loop.overruns <= 1
