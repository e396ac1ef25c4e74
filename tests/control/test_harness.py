"""Short closed-loop runs with the in-process SimRobot (no serial, no sleeping)."""

from __future__ import annotations

import time

from control.harness import run_episode
from control.navigator import FusedNavigator, StepDiagnostics
from protocol import params_for
from sim_firmware.world import load_world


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
