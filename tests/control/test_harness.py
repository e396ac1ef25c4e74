"""Short closed-loop runs with the in-process SimRobot (no serial, no sleeping)."""

from __future__ import annotations

import time

import numpy as np

from control.navigator import FusedNavigator, NavigatorConfig, StepDiagnostics
from protocol import params_for
from sim_firmware.lab.harness import run_episode
from sim_firmware.world import World, load_world


def test_office_reaches_goal_without_collision() -> None:
    world = load_world("office")
    nav = FusedNavigator(sonar_poses=params_for("p2dx").sonars)
    t0 = time.perf_counter()
    ep = run_episode(world, nav, seed=1, noise=True, max_time=100.0)
    wall = time.perf_counter() - t0
    m = ep.metrics
    assert m.success, m
    assert m.collisions == 0
    assert m.final_goal_distance <= 0.25
    assert m.time < 100.0 and wall < 0.2 * m.time  # far faster than real time
    d = ep.trace.diag[0]
    assert isinstance(d, StepDiagnostics)
    assert set(d.controllers) == {"CN", "WF_L", "WF_R", "GS", "OA"}
    assert any(x.phase_change for x in ep.trace.diag)
    assert all(x.controllers["OA"].active for x in ep.trace.diag)  # Sec. IV: OA always on


def test_episode_is_deterministic_per_seed() -> None:
    world = load_world("office")
    nav = FusedNavigator(sonar_poses=params_for("p2dx").sonars)
    a = run_episode(world, nav, seed=3, noise=True, max_time=15.0)
    b = run_episode(world, nav, seed=3, noise=True, max_time=15.0)
    assert a.trace.true_pose == b.trace.true_pose


def _slot_world() -> World:
    """A room with a 0.45 m slot (narrower than the 0.5 m robot) straight between the start
    and the goal; the way round the two boxes is open."""

    def box(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
        return [[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]]

    seg = box(-1, -2.5, 6, 2.5) + box(1.5, 0.225, 1.8, 1.2) + box(1.5, -1.2, 1.8, -0.225)
    return World(np.array(seg, dtype=float), goal=(4.0, 0.0), name="slot")


def test_stuck_in_front_of_a_narrow_slot_escapes_and_goes_round() -> None:
    """Aimed at a slot it cannot pass, the robot stops short (the lateral forces cancel and
    the speed caps hold u at 0). Without the stuck escape it often stays there for good;
    with it the spot is remembered as a dead end and the robot turns away and goes round
    (8 seeds; measured 7/8 with, 4/8 without)."""
    world = _slot_world()
    poses = params_for("p2dx").sonars
    reached = {}
    for stuck_time in (3.0, 0.0):
        nav = FusedNavigator(NavigatorConfig(stuck_time=stuck_time), sonar_poses=poses)
        eps = [run_episode(world, nav, seed=s, noise=True, max_time=60) for s in range(8)]
        assert all(e.metrics.collisions == 0 for e in eps)
        reached[stuck_time] = sum(e.metrics.success for e in eps)
    assert reached[3.0] >= 6 and reached[0.0] <= 4
