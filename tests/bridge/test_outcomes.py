"""Every goal outcome through the whole daemon on the emulator: the firmware (corridor world,
noise on, seed 1, MobileSim-style TCP session) and the daemon in this process over ``sim://``,
goals in sequence over Zenoh on loopback, then the daemon's log lines for each. The ground truth
is the in-process firmware's true pose (the odometry frame and the world frame coincide at the
start). No process boundary is under test here (the subprocess path is test_e2e.py's); the rest
of the outcomes (blocked, link_lost, odometry_reset, paused/resumed) and the opt-in growing
radius are in-process in test_logic.py.
"""

from __future__ import annotations

import logging

import pytest

from bridge.messages import GoalResult

from .inproc import run_inproc
from .procs import Watcher

K = 5.0  # simulated seconds per wall second
GOAL_TIMEOUT = 15.0  # simulated s: the unreachable goal ends after this


def _ended(w: Watcher, gid: str) -> GoalResult:
    w.wait_for(
        lambda w: w.nav.last_result is not None and w.nav.last_result.id == gid,
        (GOAL_TIMEOUT + 5.0) / K + 10.0,
        f"goal {gid} ended",
    )
    res = w.nav.last_result
    assert res is not None
    return res


def test_each_goal_outcome_through_the_daemon(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="bridge")
    url = f"sim://corridor?seed=1&tcp=1&time_scale={K:g}"
    nav = {"goal_timeout": GOAL_TIMEOUT, "k_sigma": 3.0}
    with run_inproc(url, scale=K, cli={"nav": nav}) as ip:
        w = ip.w
        # reached_uncertain: 2 cm cannot be supported by the estimate's uncertainty. The
        # first goal: its covariance covers the whole path from the odometry origin (each
        # goal restarts the navigator's localizer from raw odometry; see the README)
        rep = w.goal(1.0, 0.0, tolerance=0.02)
        assert rep.accepted and rep.id == "g1"
        assert (rep.tolerance, rep.radius, rep.radius_growth, rep.k_sigma) == (0.02, 0.02, 0, 3)
        res = _ended(w, "g1")
        assert res.outcome == "reached_uncertain", res
        assert res.sigma is not None and res.error_bound is not None and res.sigma > 0
        assert res.distance is not None and res.distance <= 0.05  # settle radius
        assert res.error_bound == res.distance + 3 * res.sigma > res.radius == 0.02
        assert "may be that far off" in res.detail
        true_d = ip.true_distance((1.0, 0.0))
        print(f"\ng1 {res.outcome}: true {true_d:.3f} m; {res.detail}")
        assert true_d <= res.error_bound, (true_d, res)  # the stated error covers the truth
        # nav carried the estimate with its covariance while the goal ran
        navs = [n for n in w.history["nav"] if n.goal is not None and n.goal.id == "g1"]
        assert navs and all(n.pose is not None and n.pose_cov is not None for n in navs)
        c = navs[-1].pose_cov
        assert c is not None and len(c) == 3 and all(len(r) == 3 for r in c)
        assert c[0][1] == c[1][0] and c[0][0] > 0 and c[1][1] > 0 and c[2][2] > 0
        sig = navs[-1].pose_sigma
        assert sig is not None and max(c[0][0], c[1][1]) <= sig**2 + 1e-12
        assert all(n.goal.radius == 0.02 and n.goal.k_sigma == 3 for n in navs if n.goal)
        # ... and the heading corrections' footing: along the corridor's walls, not paused
        loc = navs[-1].localization
        assert loc is not None and loc.references >= 1 and not loc.paused, loc
        assert all(n.localization is not None for n in navs)

        # reached: a short goal further down the corridor, and it is true
        rep = w.goal(2.0, 0.0, tolerance=0.3)
        assert rep.accepted and rep.id == "g2" and rep.radius == 0.3
        res = _ended(w, "g2")
        assert res.outcome == "reached", res
        assert res.distance is not None and res.distance <= 0.06  # approach: 0.2 x tol
        assert res.error_bound is not None and res.error_bound <= res.radius == 0.3
        true_d = ip.true_distance((2.0, 0.0))
        print(f"g2 {res.outcome}: true {true_d:.3f} m; {res.detail}")
        assert true_d <= 0.3

        # cancelled: stop while driving
        rep = w.goal(3.0, 0.0)
        assert rep.accepted and rep.id == "g3" and rep.tolerance == 0.25  # nav.tolerance
        w.wait_for(lambda w: w.nav.u > 0.05, 5, "g3 driving")
        w.put("cmd/stop")
        res = _ended(w, "g3")
        assert res.outcome == "cancelled" and res.detail == "stop requested"
        w.wait_for(lambda w: w.status.mode == "stopped", 5, "stopped")

        # preempted by a new goal, which the e-stop then ends
        assert w.goal(3.0, 0.0).id == "g4"
        w.wait_for(lambda w: w.nav.goal is not None and w.nav.goal.id == "g4", 5, "g4")
        assert w.goal(3.5, 0.0).id == "g5"
        assert _ended(w, "g4").outcome == "preempted"
        w.wait_for(lambda w: w.nav.goal is not None and w.nav.goal.id == "g5", 5, "g5")
        w.put("cmd/estop", {"action": "engage"})
        res = _ended(w, "g5")
        assert res.outcome == "estop" and w.status.mode == "estop"
        w.put("cmd/estop", {"action": "clear"})
        w.wait_for(lambda w: w.status.mode == "idle", 5, "e-stop cleared")

        # unreachable: not reached within nav.goal_timeout
        rep = w.goal(28.0, 0.0)
        assert rep.accepted and rep.id == "g6"
        res = _ended(w, "g6")
        assert res.outcome == "unreachable" and "15 s" in res.detail
        assert res.sigma is None  # not an arrival: no arrival judgement
    # the daemon's log, as its process would print it (bridge/cli.py: "LEVEL logger: message")
    log = "\n".join(f"{r.levelname} {r.name}: {r.getMessage()}" for r in caplog.records)
    for line in (
        "goal g1 accepted: (1.00, 0.00), tolerance 0.020 m, radius 0.020 m",
        "INFO bridge.modes: goal g1 reached_uncertain: estimate ",
        "INFO bridge.modes: goal g2 reached: estimate ",
        "INFO bridge.modes: goal g3 cancelled: stop requested (",
        "INFO bridge.modes: goal g4 preempted: replaced by a new goal",
        "INFO bridge.modes: goal g5 estop: e-stop engaged",
        "INFO bridge.modes: goal g6 unreachable: not reached within 15 s",
    ):
        assert line in log, (line, log[-3000:])
