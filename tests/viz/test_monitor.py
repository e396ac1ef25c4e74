"""pioneer-monitor: 80x24 with every header line, key ages, stale values blanked, "daemon gone"
from a real liveliness token, and `--once` against a real daemon."""

from __future__ import annotations

import subprocess
import time

import zenoh

from bridge.messages import (
    ControllerMsg,
    ErrorCounters,
    GoalMsg,
    LoopStats,
    Nav,
    Odom,
    RobotIdentity,
    Sonar,
    SonarPoseMsg,
    Status,
)
from bridge.monitor import Latest, render
from sim_firmware.launch import PY
from tests.bridge.conftest import free_port

from .conftest import Robot

HEADERS = (
    "pioneer-monitor",
    "age ",
    "link ",
    "robot ",
    "mode ",
    "stall ",
    "loop ",
    "errors ",
    "odom ",
    "nav ",
    "last ",
    "sonar ",
)


def _snap(link: str = "connected") -> dict[str, object]:
    status = Status(
        t=10.0,
        link=link,  # type: ignore[arg-type]
        link_detail="robot answered on /dev/pts/3 after 2 tries",
        robot=RobotIdentity(name="pioneer-sim", robot_class="Pioneer", subclass="p3dx-sh"),
        motors_enabled=True,
        battery_v=12.9,
        mode="navigating",
        mode_detail="goal g12",
        loop=LoopStats(
            target_hz=10, rate_hz=10.0, cycles=999999, overruns=123, late_sips=4567, sip_age_ms=0.2
        ),
        errors=ErrorCounters(
            bad_checksum=12345,
            bad_length=12345,
            junk_bytes=1234567,
            link_losses=123,
            bad_commands=12345,
        ),
    )
    nav = Nav(
        t=10.0,
        state="navigating",
        goal=GoalMsg(id="g12", x=-10.25, y=-10.5, tolerance=0.25, radius=0.25, travelled=3.0),
        distance=12.34,
        elapsed=123.4,
        u=0.3,
        w=-0.25,
        system_energy=-123.456,
        phase_change=True,
        controllers=[
            ControllerMsg(
                name=n,
                u=0.3,
                w=-1.25,
                covariance_u=1e12,
                covariance_w=1.0,
                active=True,
                in_context=True,
                energy=-123.456,
            )
            for n in ("CN", "WF_L", "WF_R", "GS", "OA")
        ],
    )
    sonar = Sonar(
        t=10.0,
        ranges=[4.99] * 16,
        stamps=[10.0] * 16,
        max_range=5.0,
        poses=[SonarPoseMsg(x=0.1, y=0.1, heading=-3.14) for _ in range(16)],
    )
    odom = Odom(t=10.0, x=-123.456, y=-123.456, theta=-3.14, v=-0.75, w=-1.5)
    return {"odom": odom, "sonar": sonar, "status": status, "nav": nav}


def _fits(frame: str) -> list[str]:
    lines = frame.split("\n")
    assert len(lines) <= 23, len(lines)  # 24 rows with the cursor line
    assert max(len(ln) for ln in lines) <= 80, max(lines, key=len)
    for h in HEADERS:
        assert any(ln.startswith(h) for ln in lines), h
    return lines


def test_frame_fits_80x24_with_every_header_line() -> None:
    ages = dict.fromkeys(("odom", "sonar", "status", "nav"), 0.1)
    lines = _fits(render("pioneer/pioneer1", _snap(), ages, dict.fromkeys(ages, 10.0)))
    assert "(Ctrl-C to quit)" in lines[0] and "daemon present" in lines[0]
    assert lines[1].startswith("age ") and "odom 0.1s" in lines[1] and "nav 0.1s" in lines[1]
    assert any("x -123.456 m" in ln for ln in lines)
    assert sum(ln.startswith("sonar ") for ln in lines) == 4


def test_once_has_no_ctrl_c_hint() -> None:
    ages = dict.fromkeys(("odom", "sonar", "status", "nav"), 0.1)
    frame = render("pioneer/x", _snap(), ages, {}, once=True)
    assert "Ctrl-C" not in frame


def test_stale_keys_and_a_down_link_are_blanked() -> None:
    ages = {"odom": 3.0, "sonar": 0.1, "status": 0.1, "nav": 0.1}
    lines = _fits(render("pioneer/x", _snap(), ages, {}))
    assert "odom 3.0s!" in lines[1]
    assert "odom     -" in lines
    # link down: no frozen velocity, SIP age or sonar even though the samples are fresh
    ages = dict.fromkeys(ages, 0.1)
    lines = _fits(render("pioneer/x", _snap(link="disconnected"), ages, {}))
    assert "odom     -" in lines and any("SIP age -" in ln for ln in lines)
    assert not any("0.2 ms" in ln for ln in lines)
    assert any(ln.startswith("sonar    -") for ln in lines)


def test_daemon_gone_from_a_real_liveliness_token() -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    conf = zenoh.Config()
    conf.insert_json5("listen/endpoints", f'["{ep}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    from bridge.zconf import client_config

    latest = Latest()
    with zenoh.open(conf) as daemon_side, zenoh.open(client_config([ep])) as mon:
        token = daemon_side.liveliness().declare_token("pioneer/x/alive")
        sub = mon.liveliness().declare_subscriber("pioneer/x/alive", latest.on_alive, history=True)
        try:
            end = time.monotonic() + 10
            while latest.alive is not True and time.monotonic() < end:
                time.sleep(0.01)
            assert latest.alive is True
            latest.callback("status")(_sample(daemon_side, mon))
            token.undeclare()
            end = time.monotonic() + 10
            while latest.alive is not False and time.monotonic() < end:
                time.sleep(0.01)
            assert latest.alive is False
        finally:
            sub.undeclare()
    snap, ages = latest.snapshot()  # a fresh status sample, but its daemon is gone
    assert snap["status"].link == "connected" and ages["status"] < 10
    frame = render("pioneer/x", snap, ages, {}, alive=latest.alive, stale=60.0)
    lines = _fits(frame)
    assert "DAEMON GONE" in lines[0]
    assert "link     - (daemon gone)" in lines and "connected" not in frame


def _sample(pub: zenoh.Session, sub: zenoh.Session) -> zenoh.Sample:
    """One real sample of a status message, through Zenoh."""
    import queue

    q: queue.SimpleQueue[zenoh.Sample] = queue.SimpleQueue()
    s = sub.declare_subscriber("pioneer/x/status", q.put)
    try:
        end = time.monotonic() + 10
        while time.monotonic() < end:
            pub.put("pioneer/x/status", _snap()["status"].model_dump_json())  # type: ignore[attr-defined]
            try:
                return q.get(timeout=0.1)
            except queue.Empty:
                continue
        raise AssertionError("no sample")
    finally:
        s.undeclare()


def test_once_against_a_real_daemon(robot: Robot) -> None:
    r = subprocess.run(
        [PY, "-m", "bridge.monitor", "--once", *robot.client_args()],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    lines = _fits(r.stdout.rstrip("\n"))
    assert "Ctrl-C" not in r.stdout and "daemon present" in lines[0]
    assert any(ln.startswith("link     connected") for ln in lines)
