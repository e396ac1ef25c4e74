"""Pure loop logic: modes, limits, schedule, sonar ring, sdnotify."""

from __future__ import annotations

import logging
import math
import os
import socket
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bridge.limits import VelocityLimiter
from bridge.modes import ModeMachine
from bridge.schedule import Schedule
from bridge.sdnotify import Notifier, notify, watchdog_interval
from control.outcome import ArrivalConfig
from protocol.sonar_ring import SonarRing


@dataclass
class Diag:
    """The two StepDiagnostics fields the mode machine judges arrival by."""

    pose: tuple[float, float, float]
    pose_cov: tuple[tuple[float, float, float], ...] | None


def cov(sigma: float) -> tuple[tuple[float, float, float], ...]:
    return ((sigma**2, 0.0, 0.0), (0.0, sigma**2, 0.0), (0.0, 0.0, 1e-4))


class StraightNav:
    """Drives at 0.3 m/s; reports the odometry as its estimate with an isotropic position sd
    ``sigma`` (None: no diagnostics at all). Enough to test the mode machine."""

    def __init__(self, sigma: float | None = 0.01) -> None:
        self.resets = self.goals = self.tracked = 0
        self.sigma = sigma

    def step(
        self, ranges: Sequence[float], pose: tuple[float, float, float], goal: Any, dt: float
    ) -> tuple[float, float, Any]:
        return 0.3, 0.1, None if self.sigma is None else Diag(pose, cov(self.sigma))

    def reset(self) -> None:
        self.resets += 1

    def new_goal(self) -> None:
        self.goals += 1

    def track(self, ranges: Sequence[float], pose: tuple[float, float, float], dt: float) -> Any:
        self.tracked += 1
        return pose


def machine() -> ModeMachine:
    return ModeMachine(StraightNav(), default_tolerance=0.2, goal_timeout=10.0, deadman=0.5)


R = np.full(16, 5.0)


def test_goal_reached_and_timeout() -> None:
    m = machine()
    d = m.request_goal(1.0, 0.0, None, 0.0, link_ok=True)
    assert d.accepted and d.id == "g1" and m.mode == "navigating"
    out = m.step(0.1, 0.1, (0.0, 0.0, 0.0), R)
    assert out.motion and out.v == 0.3
    m.step(0.2, 0.1, (0.85, 0.0, 0.0), R)  # 0.15 m left: inside the tolerance, not yet ended
    assert m.mode == "navigating" and m.goal_distance == pytest.approx(0.15)
    m.step(0.3, 0.1, (0.92, 0.0, 0.0), R)  # 0.08 m left: > approach 0.2 x 0.2 m and > 5 cm
    assert m.mode == "navigating"
    m.step(0.4, 0.1, (0.97, 0.0, 0.0), R)  # 0.03 m <= 0.05 m (settle)
    assert m.mode == "idle" and m.last_result is not None
    res = m.last_result
    assert res.outcome == "reached" and res.id == "g1" and m.detail == "goal g1 reached"
    assert res.sigma == pytest.approx(0.01) and res.error_bound == pytest.approx(0.06)
    assert res.radius == 0.2 and res.distance == pytest.approx(0.03)
    d = m.request_goal(5.0, 0.0, 0.5, 1.0, link_ok=True)
    m.step(11.5, 0.1, (0.0, 0.0, 0.0), R)
    assert m.last_result.outcome == "unreachable" and m.last_result.id == d.id
    assert not m.step(11.6, 0.1, (0.0, 0.0, 0.0), R).motion


def test_the_pose_estimate_carries_on_between_goals() -> None:
    """A goal starts the navigator's control state over but keeps its pose estimate (same
    odometry frame); between goals it is fed every cycle; a reset odometry frame resets it."""
    m = machine()
    nav = m.navigator
    assert isinstance(nav, StraightNav)
    m.step(0.1, 0.1, (0.0, 0.0, 0.0), R)  # idle
    m.request_goal(1.0, 0.0, None, 0.2, link_ok=True)
    m.step(0.3, 0.1, (0.5, 0.0, 0.0), R)  # navigating: step, not track
    assert (nav.tracked, nav.goals, nav.resets) == (1, 1, 0)
    m.request_stop(0.4)
    m.step(0.5, 0.1, (0.5, 0.0, 0.0), R)
    m.step(0.6, 0.1, (0.5, 0.0, 0.0), R)
    assert (nav.tracked, nav.goals, nav.resets) == (3, 1, 0)
    m.link_restored(0.7, "odometry restarted at (0, 0, 0)")
    assert nav.resets == 1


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
    s.resync(6.03)  # set-up work (a reconnect) ran past two slots: skipped, not counted
    assert s.overruns == 1 and math.isclose(s.next_tick(), 6.1)
    s.resync(6.05)  # the next slot is still ahead: nothing changes
    assert math.isclose(s.next_tick(), 6.1)
    s2 = Schedule(0.1, origin=0.0, lead=0.002, gain=0.5)
    for k in range(30):  # SIPs arrive 40 ms after each slot -> ticks move towards them
        s2.align(k * 0.1 + 0.04 + (s2.origin - s2.origin % 0.1))
    assert math.isclose(s2.origin % 0.1, 0.042, abs_tol=1e-3)


def test_sonar_ring_merges_partial_readings() -> None:
    ring = SonarRing(16, 5.0)
    assert not np.all(np.isfinite(ring.stamps))  # not every sonar read yet
    ring.update({0: 1.0, 1: 2.0}, 0.1)
    ring.update({1: 2.5, 15: 9.0}, 0.2)
    assert ring.ranges[0] == 1.0 and ring.ranges[1] == 2.5 and ring.ranges[15] == 5.0
    assert ring.stamps[0] == 0.1 and ring.stamps[1] == 0.2
    ring.update({i: 3.0 for i in range(16)}, 0.3)
    assert np.all(np.isfinite(ring.stamps))  # every sonar read at least once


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
    from protocol import commands_si as si
    from protocol.reflector import Reflector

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


def _drive_19_65(m: ModeMachine) -> None:
    m.request_goal(20.0, 0.0, 0.1, 0.0, link_ok=True)
    for k in range(196):  # drive 19.5 m along x in 0.1 m steps
        m.step(0.01 * k, 0.1, (0.1 * k, 0.0, 0.0), R)
    assert m.mode == "navigating"  # 0.5 m left
    m.step(2.0, 0.1, (19.65, 0.0, 0.0), R)  # 0.35 m left


def test_goal_radius_grows_with_distance_travelled_only_when_opted_in() -> None:
    m = machine()
    assert m.arrival.grow_with_path == 0.0  # default: the radius is the tolerance
    _drive_19_65(m)
    assert m.mode == "navigating" and m.goal is not None and m.goal.radius == 0.1
    m = machine()
    m.arrival = ArrivalConfig(grow_with_path=0.02)  # paper Sec. V
    _drive_19_65(m)  # 0.35 m left < 0.02 x 19.65 m; 0.35 + 2 x 0.01 <= 0.393
    res = m.last_result
    assert res is not None and res.outcome == "reached"
    assert res.radius == pytest.approx(0.393) and "grown from 0.1 m" in res.detail


def test_reached_only_when_the_uncertainty_supports_the_tolerance() -> None:
    nav = StraightNav(sigma=0.1)
    m = ModeMachine(nav, default_tolerance=0.2, goal_timeout=10.0, deadman=0.5)
    d = m.request_goal(1.0, 0.0, None, 0.0, link_ok=True)
    assert (d.tolerance, d.radius) == (0.2, 0.2)
    m.step(0.1, 0.1, (0.96, 0.0, 0.0), R)  # estimate 4 cm off, but sd 10 cm
    res = m.last_result
    assert res is not None and res.outcome == "reached_uncertain" and m.mode == "idle"
    assert res.sigma == pytest.approx(0.1) and res.error_bound == pytest.approx(0.34)
    assert "0.340 m > radius 0.200 m" in res.detail
    # a larger k_sigma makes the same evidence uncertain; a smaller one makes it reached
    nav.sigma = 0.03
    m.arrival = ArrivalConfig(k_sigma=6.0)
    m.request_goal(2.0, 0.0, None, 1.0, link_ok=True)
    m.step(1.1, 0.1, (1.96, 0.0, 0.0), R)
    assert m.last_result.outcome == "reached_uncertain"  # 0.04 + 6 x 0.03 > 0.2
    m.arrival = ArrivalConfig(k_sigma=1.0)
    m.request_goal(3.0, 0.0, None, 2.0, link_ok=True)
    m.step(2.1, 0.1, (2.96, 0.0, 0.0), R)
    assert m.last_result.outcome == "reached"
    # a navigator that reports no covariance never claims "reached"
    nav.sigma = None
    m.request_goal(4.0, 0.0, None, 3.0, link_ok=True)
    m.step(3.1, 0.1, (3.99, 0.0, 0.0), R)
    res = m.last_result
    assert res.outcome == "reached_uncertain" and res.sigma is None and res.error_bound is None
    assert "unknown" in res.detail


def test_every_outcome_and_pause_is_logged_at_info(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="bridge.modes")
    m = ModeMachine(
        StraightNav(), 0.2, goal_timeout=10.0, deadman=0.5, on_link_loss="resume", resume_within=5
    )
    m.request_goal(1.0, 0.0, None, 0.0, link_ok=True)  # g1 reached
    m.step(0.1, 0.1, (0.96, 0.0, 0.0), R)
    m.arrival = ArrivalConfig(k_sigma=20.0)
    m.request_goal(1.0, 0.0, None, 0.2, link_ok=True)  # g2 reached_uncertain
    m.step(0.3, 0.1, (0.96, 0.0, 0.0), R)
    m.request_goal(5.0, 0.0, None, 1.0, link_ok=True)  # g3 unreachable
    m.step(11.5, 0.1, (0.0, 0.0, 0.0), R)
    m.request_goal(5.0, 0.0, None, 12.0, link_ok=True)  # g4 preempted by g5
    m.request_goal(5.0, 0.0, None, 12.1, link_ok=True)
    m.request_stop(12.2)  # g5 cancelled
    m.request_goal(5.0, 0.0, None, 12.3, link_ok=True)
    m.engage_estop(12.4)  # g6 estop
    m.clear_estop()
    m.request_goal(5.0, 0.0, None, 13.0, link_ok=True)  # g7 paused, resumed, link_lost
    m.step(13.1, 0.1, (0.0, 0.0, 0.0), R)
    m.link_lost(13.5, "robot link lost (EOF)")
    m.link_restored(14.0, None)
    m.link_lost(14.5)
    m.check_pause(20.0)
    m.request_goal(5.0, 0.0, None, 21.0, link_ok=True)  # g8 odometry_reset
    m.link_lost(21.5)
    m.link_restored(22.0, "odometry restarted at (0, 0, 0)")
    m.request_goal(5.0, 0.0, None, 23.0, link_ok=True)  # g9 blocked
    m.sense_contact(front=True, rear=False, stall=False, now=23.1)
    m.sense_contact(front=True, rear=False, stall=False, now=25.2)
    lines = [r.getMessage() for r in caplog.records if r.levelno == logging.INFO]
    expect = [
        "goal g1 reached: estimate 0.040 m from the goal, sigma 0.010 m, error bound 0.070 m",
        "goal g2 reached_uncertain: estimate 0.040 m from the goal, but sigma 0.010 m, error "
        "bound 0.240 m > radius 0.200 m",
        "goal g3 unreachable: not reached within 10 s (5.00 m from the goal by the estimate)",
        "goal g4 preempted: replaced by a new goal",
        "goal g5 cancelled: stop requested",
        "goal g6 estop: e-stop engaged",
        "goal g7 paused: robot link lost (EOF)",
        "goal g7 resumed after 0.5 s",
        "goal g7 paused: robot link lost",
        "goal g7 link_lost: link not back within 5 s",
        "goal g8 paused",
        "goal g8 odometry_reset: odometry restarted at (0, 0, 0)",
        "goal g9 blocked: front bumper pressed for 2 s",
    ]
    assert len(lines) == len(expect), lines
    for line, start in zip(lines, expect, strict=True):
        assert line.startswith(start), (line, start)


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


def test_controller_msg_is_the_diag_dataclass_on_the_wire() -> None:
    """ControllerMsg's fields are derived from control's ControllerDiag (one definition): a
    field added there appears on <p>/nav, in order, and inf/nan are made JSON-safe."""
    import dataclasses

    from bridge.messages import ControllerMsg
    from bridge.telemetry import controller_msg
    from control.diag import ControllerDiag

    names = [f.name for f in dataclasses.fields(ControllerDiag)]
    assert list(ControllerMsg.model_fields) == ["name", *names]
    d = ControllerDiag(0.2, -0.1, math.inf, 0.5, True, False, math.nan)
    m = controller_msg("goal_seeking", d)
    assert m.model_dump() == {
        "name": "goal_seeking",
        "u": 0.2,
        "w": -0.1,
        "covariance_u": 1e300,
        "covariance_w": 0.5,
        "active": True,
        "in_context": False,
        "energy": 0.0,
    }
    assert ControllerMsg.model_json_schema()["required"] == ["name", *names]
