"""The daemon in this process over ``sim://`` (the firmware in-process behind pyserial's
``serial_for_url``), with a real Zenoh session watching: the same path as the subprocess
acceptance tests (test_e2e.py) without starting any process, so it is cheap enough to run the
whole daemon many times."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import pytest

from .inproc import InProc, run_inproc
from .procs import Watcher

K = 5.0
SIM = f"sim://office?seed=1&time_scale={K:g}"


@pytest.fixture
def inproc(request: pytest.FixtureRequest) -> Iterator[InProc]:
    with run_inproc(getattr(request, "param", SIM), scale=K) as ip:
        yield ip


def test_connects_over_sim_url_and_reports(inproc: InProc) -> None:
    w = inproc.w
    w.wait_for(lambda w: w.counts["odom"] >= 10, inproc.wall(3) + 5, "odometry")
    st = w.status
    assert st.robot is not None and st.robot.subclass == "p3dx-sh"
    assert st.errors.link_losses == 0 and st.errors.bad_checksum == 0
    assert st.motors_enabled and st.sonar_enabled
    assert inproc.daemon.link.params is not None and inproc.daemon.link.params.name == "p3dx-sh"


def test_teleop_moves_and_stop_holds_zero(inproc: InProc) -> None:
    w = inproc.w
    end = time.monotonic() + inproc.wall(6) + 5
    while time.monotonic() < end and not ("odom" in w.latest and w.odom.v > 0.3):
        w.put("cmd/vel", {"v": 3.0, "w": 0.0})  # far above limits.max_v = 0.5 m/s
        w.pump()
        time.sleep(inproc.wall(0.1))  # teleop at 10 Hz, inside the 0.5 s dead-man
    assert w.odom.v > 0.3, w.latest
    vmax = max(o.v for o in w.history["odom"])
    assert 0.3 < vmax <= 0.5 + 0.02  # the limit is applied last

    def stopped(w: Watcher) -> bool:
        w.put("cmd/stop")  # idempotent; a put may be dropped under congestion (Zenoh default)
        return w.status.mode == "stopped"

    w.wait_for(stopped, 5, "stopped")
    w.wait_for(lambda w: abs(w.odom.v) < 0.01, inproc.wall(4) + 5, "standing")


def test_goal_is_accepted_and_steered_towards(inproc: InProc) -> None:
    w = inproc.w
    rep = w.goal(2.0, 0.0, tolerance=0.3)
    assert rep.accepted and rep.id
    w.wait_for(lambda w: w.nav.state == "navigating", 5, "navigating")
    start = w.odom
    w.wait_for(
        lambda w: math.hypot(w.odom.x - start.x, w.odom.y - start.y) > 0.3,
        inproc.wall(10) + 5,
        "progress towards the goal",
    )
    assert w.nav.goal is not None and w.nav.goal.id == rep.id


@pytest.mark.parametrize(
    "inproc", [f"faulty://{SIM}&checksum=0.05&garbage=0.05&fault_seed=3&dir=r2h"], indirect=True
)
def test_seeded_line_faults_are_counted_and_survived(inproc: InProc) -> None:
    """faulty:// corrupts 5 % of the robot's packets (and puts garbage before 5 %): the decoder
    counts them, the link stays up (a SIP lost now and then is no loss)."""
    w = inproc.w
    w.wait_for(
        lambda w: w.status.errors.bad_checksum >= 3 and w.status.errors.junk_bytes > 0,
        inproc.wall(20) + 10,
        "corrupted packets counted",
    )
    assert w.status.link == "connected" and w.status.errors.link_losses == 0
    port = inproc.daemon.link._port
    assert port is not None and port.stats["r2h"].checksum_corrupted >= 3  # type: ignore[attr-defined]
    assert port.stats["h2r"].checksum_corrupted == 0  # type: ignore[attr-defined]
