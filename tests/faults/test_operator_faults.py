"""Operator-side faults: a teleop sender that dies, a latched e-stop, bumper/stall contact."""

from __future__ import annotations

import json
import math
import signal
import time
from collections.abc import Callable

from tests.bridge.inproc import run_inproc

from .harness import Rig, last_put, start_sender, wait_for

DEADMAN = 0.5  # teleop.deadman default (s)
K = 5.0  # time scale of the in-process test


def test_teleop_sender_dies(direct_rig: Rig) -> None:
    rig = direct_rig
    rig.wait_connected()
    sender = start_sender(rig, "cmd/vel", json.dumps({"v": 0.3, "w": 0.0}), 10.0)
    try:
        rig.wait_status(lambda m: m["mode"] == "teleop", 10, "teleop")
        with rig.lock:
            start = len(rig.odom)
        wait_for(lambda: any(m["v"] > 0.2 for _, m in rig.odom[start:]), 10, "moving")
        sender.signal(signal.SIGKILL)
        sender.p.wait(5)
        t_last = last_put(sender)
        t_idle, _ = rig.wait_status(lambda m: m["mode"] != "teleop", 5, "teleop ended")
        with rig.lock:
            start = len(rig.odom)

        def still() -> float | None:
            with rig.lock:
                return next((t for t, m in rig.odom[start:] if abs(m["v"]) < 0.01), None)

        t_still = wait_for(still, 5, "robot at rest")
    finally:
        sender.stop()
    print(
        f"\nteleop sender killed: mode left teleop {t_idle - t_last:.2f} s after the last "
        f"command (dead-man {DEADMAN} s); robot at rest after {t_still - t_last:.2f} s"
    )
    assert t_idle - t_last < DEADMAN + 0.25  # dead-man + one cycle + status delivery
    assert t_still - t_last < DEADMAN + 1.5  # + decel from 0.3 m/s (limiter, robot)


def test_estop_latched_across_reconnect_and_sender_restart(rig: Rig) -> None:
    rig.wait_connected()
    rig.goal(5.0, 5.5)
    rig.wait_nav(lambda m: m["state"] == "navigating", 10, "navigating")
    s1 = start_sender(rig, "cmd/estop", json.dumps({"action": "engage"}), 10.0, count=3)
    s1.p.wait(15)
    rig.wait_status(lambda m: m["estop"] and m["mode"] == "estop", 5, "estop latched")
    rig.sim.wait_line(r"ESTOP at", 5)
    # the cable is pulled and comes back: still latched
    rig.ctl.unplug(1.0)
    rig.wait_status(lambda m: m["link"] != "connected", 5, "down")
    _, st = rig.wait_status(lambda m: m["link"] == "connected", 10, "back")
    assert st["estop"] and st["mode"] == "estop", st
    # a restarted sender (new session) cannot drive or send goals
    s2 = start_sender(rig, "cmd/vel", json.dumps({"v": 0.3, "w": 0.0}), 10.0, count=10)
    s2.p.wait(15)
    r = rig.get("goal", json.dumps({"x": 1.0, "y": 0.0}))
    assert r["accepted"] is False and "e-stop" in r["reason"], r
    _, st = rig.wait_status(lambda m: True, 5, "status")
    assert st["estop"] and st["mode"] == "estop", st
    # clearing is explicit
    rig.put("cmd/estop", json.dumps({"action": "clear"}))
    rig.wait_status(lambda m: not m["estop"] and m["mode"] == "idle", 5, "cleared")
    print("\ne-stop: latched through a 1 s unplug and a sender restart; cleared explicitly")
    s1.stop()
    s2.stop()


def test_bumper_contact_stops_and_reports() -> None:
    """Back into the wall 1 m behind the office start (§4 stall/bumper flags), teleop still
    coming: the daemon stops commanding into the wall and says why. Daemon logic: the daemon
    and the firmware run in this process over sim:// (the ground truth is the firmware's)."""
    with run_inproc(f"sim://office?seed=1&time_scale={K:g}", scale=K) as ip:
        w = ip.w

        def teleop_until(pred: Callable[[], bool], sim_seconds: float, what: str) -> None:
            end = time.monotonic() + ip.wall(sim_seconds) + 10  # generous on a loaded box
            while not pred():
                assert time.monotonic() < end, f"timed out waiting for {what}"
                w.put("cmd/vel", {"v": -0.3, "w": 0.0})  # the operator keeps asking
                w.pump()
                time.sleep(ip.wall(0.1))  # teleop at 10 Hz (simulated), inside the dead-man

        def contact() -> bool:
            st = w.status
            return bool(st.stall_left or st.stall_right or st.bumpers_rear or st.bumpers_front)

        teleop_until(contact, 20, "stall/bumper reported")
        t_hit = w.status.t
        poses: list[tuple[float, float, float]] = []

        def at_rest() -> bool:  # the true pose put for the last 5 teleop periods (0.5 s)
            poses.append(ip.true_pose())
            last = poses[-6:]
            return len(last) == 6 and max(math.dist(p[:2], last[-1][:2]) for p in last) < 1e-4

        teleop_until(at_rest, 8, "robot at rest")
        t_rest = w.status.t
        teleop_until(lambda: w.status.t - t_hit > 1.0, 3, "1 s of contact")
        st = w.status
        moved = math.dist(ip.true_pose()[:2], poses[-1][:2])
        print(
            f"\ncontact: status stall {st.stall_left}/{st.stall_right} bumpers rear "
            f"{st.bumpers_rear:#x}, robot at rest {t_rest - t_hit:.2f} simulated s after the "
            f"report (moved {moved * 1000:.3f} mm since), "
            f"daemon mode {st.mode} ({st.mode_detail!r})"
        )
        assert moved < 1e-4, poses  # still at rest against the wall, teleop still coming
        assert st.mode == "stopped", st  # the daemon stopped commanding into the wall
        assert "bumper" in st.mode_detail or "stall" in st.mode_detail, st
