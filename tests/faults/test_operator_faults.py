"""Operator-side faults: a teleop sender that dies, a latched e-stop, bumper/stall contact."""

from __future__ import annotations

import json
import signal
import time

from .harness import Rig, last_put, start_sender, wait_for

DEADMAN = 0.5  # teleop.deadman default (s)


def test_teleop_sender_dies(rig: Rig) -> None:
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


def test_bumper_contact_stops_and_reports(rig: Rig) -> None:
    """Back into the wall 1 m behind the office start (§4 stall/bumper flags)."""
    rig.wait_connected()
    sender = start_sender(rig, "cmd/vel", json.dumps({"v": -0.3, "w": 0.0}), 10.0)
    try:
        t_hit, _ = rig.wait_status(
            lambda m: (
                m["stall_left"] or m["stall_right"] or m["bumpers_rear"] or m["bumpers_front"]
            ),
            20,
            "stall/bumper reported",
        )
        t_rest = wait_for(lambda: rig.robot_stopped_after(t_hit), 8, "robot at rest")
        wait_for(lambda: time.monotonic() - t_hit > 1.0, 3, "1 s of contact")
        st = rig.last_status()
        assert st is not None
        print(
            f"\ncontact: status stall {st['stall_left']}/{st['stall_right']} bumpers rear "
            f"{st['bumpers_rear']:#x}, robot at rest {t_rest - t_hit:.2f} s after the report, "
            f"daemon mode {st['mode']} ({st.get('mode_detail')!r})"
        )
        assert rig.robot_stopped_after(t_hit) is not None
        assert st["mode"] == "stopped", st  # the daemon stopped commanding into the wall
        assert "bumper" in st.get("mode_detail", "") or "stall" in st.get("mode_detail", ""), st
    finally:
        sender.stop()
