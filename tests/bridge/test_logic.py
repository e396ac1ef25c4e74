"""Pure loop logic: modes, limits, schedule, sonar ring, sdnotify."""

from __future__ import annotations

import math
import os
import socket
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bridge.limits import VelocityLimiter
from bridge.modes import ModeMachine
from bridge.schedule import Schedule
from bridge.sdnotify import Notifier, notify, watchdog_interval
from bridge.sonar_ring import SonarRing


class StraightNav:
    """Drives at 0.3 m/s towards the goal heading; enough to test the mode machine."""

    def __init__(self) -> None:
        self.resets = 0

    def step(
        self, ranges: Sequence[float], pose: tuple[float, float, float], goal: Any, dt: float
    ) -> tuple[float, float, Any]:
        return 0.3, 0.1, None

    def reset(self) -> None:
        self.resets += 1


def machine() -> ModeMachine:
    return ModeMachine(StraightNav(), default_tolerance=0.2, goal_timeout=10.0, deadman=0.5)


R = np.full(16, 5.0)


def test_goal_reached_and_timeout() -> None:
    m = machine()
    d = m.request_goal(1.0, 0.0, None, 0.0, link_ok=True)
    assert d.accepted and d.id == "g1" and m.mode == "navigating"
    out = m.step(0.1, 0.1, (0.0, 0.0, 0.0), R)
    assert out.motion and out.v == 0.3
    m.step(0.2, 0.1, (0.85, 0.0, 0.0), R)
    assert m.mode == "idle" and m.last_result is not None
    assert m.last_result.outcome == "reached" and m.last_result.id == "g1"
    d = m.request_goal(5.0, 0.0, 0.5, 1.0, link_ok=True)
    m.step(11.5, 0.1, (0.0, 0.0, 0.0), R)
    assert m.last_result.outcome == "unreachable" and m.last_result.id == d.id
    assert not m.step(11.6, 0.1, (0.0, 0.0, 0.0), R).motion


def test_goal_rejections_and_preemption() -> None:
    m = machine()
    assert m.request_goal(1, 1, None, 0.0, link_ok=False).reason == "robot link is down"
    m.geofence = 50.0
    assert "geofence" in (m.request_goal(1e6, 0.0, None, 0.0, link_ok=True).reason or "")
    m.request_goal(1, 1, None, 0.0, link_ok=True)
    m.request_goal(2, 2, None, 0.1, link_ok=True)
    assert m.last_result is not None and m.last_result.outcome == "preempted"
    m.engage_estop(0.2)
    assert m.last_result.outcome == "estop" and m.mode == "estop"
    d = m.request_goal(1, 1, None, 0.3, link_ok=True)
    assert not d.accepted and "e-stop" in (d.reason or "")
    assert not m.request_vel(0.2, 0.0, 0.3).accepted
    out = m.step(0.4, 0.1, (0, 0, 0), R)
    assert out.send_estop and not out.motion
    assert not m.step(0.5, 0.1, (0, 0, 0), R).send_estop  # one-shot
    m.clear_estop()
    assert m.mode == "idle" and m.request_vel(0.2, 0.0, 0.6).accepted


def test_teleop_deadman_and_stop() -> None:
    m = machine()
    assert m.request_vel(0.2, 0.0, 0.0, link_ok=False).reason == "robot link is down"
    m.request_vel(0.2, -0.3, 0.0)
    out = m.step(0.4, 0.1, (0, 0, 0), R)
    assert out.motion and (out.v, out.w) == (0.2, -0.3)
    out = m.step(0.6, 0.1, (0, 0, 0), R)
    assert not out.motion and m.mode == "idle"  # 0.6 s > 0.5 s dead-man
    m.request_vel(0.2, 0.0, 1.0)
    m.request_stop(1.1)
    out = m.step(1.2, 0.1, (0, 0, 0), R)
    assert out.send_stop and not out.motion and m.mode == "stopped"


def test_limiter_clamps_and_slews() -> None:
    lim = VelocityLimiter(max_v=0.5, max_w=1.0, accel=0.5, rot_accel=2.0)
    assert lim.apply(2.0, -5.0, 0.1) == (0.05, -0.2)
    for _ in range(20):
        v, w = lim.apply(2.0, -5.0, 0.1)
    assert (v, w) == (0.5, -1.0)
    v, _ = lim.apply(0.0, 0.0, 0.1)
    assert math.isclose(v, 0.45)


def test_schedule_drift_free_overruns_and_alignment() -> None:
    s = Schedule(0.1, origin=0.0, lead=0.0)
    assert s.next_tick() == 0.0
    for k in range(1, 50):
        assert math.isclose(s.advance(s.next_tick() + 0.03), k * 0.1)  # late work, no drift
    assert s.overruns == 0
    t = s.advance(5.0 + 0.35)  # next slot was 5.0; we are 3.5 periods late
    assert s.overruns == 1 and math.isclose(t, 5.4)
    s2 = Schedule(0.1, origin=0.0, lead=0.002, gain=0.5)
    for k in range(30):  # SIPs arrive 40 ms after each slot -> ticks move towards them
        s2.align(k * 0.1 + 0.04 + (s2.origin - s2.origin % 0.1))
    assert math.isclose(s2.origin % 0.1, 0.042, abs_tol=1e-3)


def test_sonar_ring_merges_partial_readings() -> None:
    ring = SonarRing(16, 5.0)
    assert not ring.complete
    ring.update({0: 1.0, 1: 2.0}, 0.1)
    ring.update({1: 2.5, 15: 9.0}, 0.2)
    assert ring.ranges[0] == 1.0 and ring.ranges[1] == 2.5 and ring.ranges[15] == 5.0
    assert ring.stamps[0] == 0.1 and ring.stamps[1] == 0.2
    ring.update({i: 3.0 for i in range(16)}, 0.3)
    assert ring.complete


def _bind(path: str) -> socket.socket:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(path)
    s.settimeout(2.0)
    return s


def test_sdnotify_path_and_abstract(tmp_path: Path) -> None:
    path = str(tmp_path / "notify.sock")
    srv = _bind(path)
    assert notify("READY=1\nSTATUS=ok", {"NOTIFY_SOCKET": path})
    assert srv.recv(1024) == b"READY=1\nSTATUS=ok"
    srv.close()
    name = f"pioneer-test-{os.getpid()}"
    srv = _bind("\0" + name)
    assert notify("WATCHDOG=1", {"NOTIFY_SOCKET": "@" + name})
    assert srv.recv(1024) == b"WATCHDOG=1"
    srv.close()
    assert not notify("READY=1", {})


def test_notifier_watchdog_rate(tmp_path: Path) -> None:
    path = str(tmp_path / "n.sock")
    srv = _bind(path)
    env = {"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "2000000", "WATCHDOG_PID": str(os.getpid())}
    assert watchdog_interval(env) == 1.0
    assert watchdog_interval({**env, "WATCHDOG_PID": "1"}) is None
    n = Notifier(env)
    n.ready("running")
    n.tick()
    n.tick()  # rate-limited: only one ping
    assert srv.recv(1024).startswith(b"READY=1")
    assert srv.recv(1024) == b"WATCHDOG=1"
    srv.setblocking(False)
    try:
        extra = srv.recv(1024)
    except BlockingIOError:
        extra = b""
    assert extra == b""
    srv.close()


def test_notify_never_blocks_when_reader_stalls(tmp_path: Path) -> None:
    path = str(tmp_path / "stall.sock")
    srv = _bind(path)  # never read: the datagram queue fills up (max_dgram_qlen)
    sent = [notify("WATCHDOG=1", {"NOTIFY_SOCKET": path}) for _ in range(500)]
    assert sent[0] and not all(sent)  # later ones are dropped instead of blocking
    srv.close()


def test_reflector_sends_changes_refreshes_motion_and_pulses() -> None:
    from bridge.reflector import Reflector
    from protocol import commands_si as si

    r = Reflector(refresh=0.5)
    assert r.cycle(0.0, 0.0, False, 0.0) == [si.vel(0.0), si.rvel(0.0)]  # first: state
    assert r.cycle(0.0, 0.0, False, 0.1) == [si.pulse()]  # nothing changed: keep-alive
    assert r.cycle(0.3, 0.0, True, 0.2) == [si.vel(0.3)]  # only what changed
    assert r.cycle(0.3, 0.0, True, 0.3) == [si.pulse()]
    assert r.cycle(0.3, 0.0, True, 0.75) == [si.vel(0.3), si.rvel(0.0)]  # 500 ms refresh
    assert r.cycle(0.3, 0.2, True, 0.8) == [si.rvel(0.2)]
    r.reset()  # after a reconnect everything is re-sent
    assert r.cycle(0.3, 0.2, True, 0.9) == [si.vel(0.3), si.rvel(0.2)]


def test_contact_stops_teleop_and_goals_but_allows_backing_away() -> None:
    m = machine()
    m.request_vel(-0.3, 0.0, 0.0)
    m.sense_contact(front=False, rear=True, stall=False, now=0.1)
    assert m.mode == "stopped" and m.detail == "rear bumper pressed"
    assert m.step(0.1, 0.1, (0, 0, 0), R).send_stop
    d = m.request_vel(-0.3, 0.0, 0.2)
    assert not d.accepted and d.reason == "rear bumper pressed" and m.mode == "stopped"
    assert m.request_vel(0.2, 0.0, 0.3).accepted and m.mode == "teleop"  # away from it
    m.sense_contact(front=False, rear=False, stall=False, now=0.4)
    m.request_goal(3.0, 0.0, None, 0.5, link_ok=True)
    m.sense_contact(front=True, rear=False, stall=False, now=0.6)
    out = m.step(0.6, 0.1, (0, 0, 0), R)
    assert m.mode == "navigating" and out.v == 0.0 and out.w == 0.1  # may turn, not push
    m.sense_contact(front=True, rear=False, stall=False, now=2.7)  # > contact_timeout (2 s)
    assert m.last_result is not None and m.last_result.outcome == "blocked"
    assert m.mode == "stopped"
    assert not m.request_goal(3.0, 0.0, None, 2.8, link_ok=True).accepted
    m.sense_contact(front=False, rear=False, stall=True, now=2.9)
    assert m.request_vel(0.1, 0.0, 3.0).reason == "motor stall"


def test_goal_radius_grows_with_distance_travelled() -> None:
    m = machine()
    m.odom_error = 0.02
    m.request_goal(20.0, 0.0, 0.1, 0.0, link_ok=True)
    for k in range(196):  # drive 19.5 m along x in 0.1 m steps
        m.step(0.01 * k, 0.1, (0.1 * k, 0.0, 0.0), R)
    assert m.mode == "navigating"  # 0.5 m left, radius 0.39 m
    m.step(2.0, 0.1, (19.65, 0.0, 0.0), R)  # 0.35 m left < 0.02 x 19.65 m
    assert m.last_result is not None and m.last_result.outcome == "reached"


def test_link_loss_end_mode_ends_goal() -> None:
    m = machine()  # on_link_loss defaults to "end" in the pure machine
    m.request_goal(3.0, 0.0, None, 0.0, link_ok=True)
    m.link_lost(1.0, "robot link lost (EOF)")
    assert m.goal is None and m.mode == "idle"
    assert m.last_result is not None and m.last_result.outcome == "link_lost"
    assert "EOF" in m.last_result.detail


def test_link_loss_resume_pauses_then_resumes_or_ends() -> None:
    m = ModeMachine(
        StraightNav(), 0.2, goal_timeout=10.0, deadman=0.5, on_link_loss="resume", resume_within=5
    )
    m.request_goal(3.0, 0.0, None, 0.0, link_ok=True)
    m.step(0.1, 0.1, (0.0, 0.0, 0.0), R)
    m.link_lost(1.0, "robot link lost (EOF)")
    assert m.mode == "paused" and m.goal is not None and m.last_result is None
    assert "paused" in m.detail and "EOF" in m.detail and "5 s" in m.detail
    m.check_pause(5.9)
    assert m.mode == "paused"
    assert not m.request_goal(1.0, 0.0, None, 5.9, link_ok=False).accepted  # link down
    m.link_restored(6.0, None)
    assert m.mode == "navigating" and m.goal is not None and m.goal.started == 5.0
    assert m.step(6.1, 0.1, (0.1, 0.0, 0.0), R).motion
    # second outage: not back in time -> link_lost with the reason
    m.link_lost(7.0)
    m.check_pause(12.1)
    assert m.goal is None and m.mode == "idle"
    assert m.last_result is not None and m.last_result.outcome == "link_lost"
    assert "not back within 5 s" in m.last_result.detail
    # third goal: the odometry was reset across the reconnect
    m.request_goal(3.0, 0.0, None, 13.0, link_ok=True)
    m.link_lost(14.0)
    m.link_restored(15.0, "odometry restarted at (0, 0, 0)")
    assert m.goal is None and m.last_result is not None
    assert m.last_result.outcome == "odometry_reset" and "restarted" in m.last_result.detail
