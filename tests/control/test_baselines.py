from __future__ import annotations

from protocol import params_for
from sim_firmware.lab.baselines import LowestCovarianceNavigator, PriorityNavigator, SchemaNavigator
from sim_firmware.lab.harness import run_episode
from sim_firmware.world import load_world

from .conftest import corridor_ranges


def test_same_interface_and_corridor_behaviour(poses) -> None:  # type: ignore[no-untyped-def]
    navs = [
        PriorityNavigator(sonar_poses=poses),
        LowestCovarianceNavigator(sonar_poses=poses),
        SchemaNavigator(sonar_poses=poses),
    ]
    r = corridor_ranges(poses, 0.3, 0.0)  # off-centre, left, in a corridor
    for nav in navs:
        nav.reset()
        u, w, _ = nav.step(r, (0.0, 0.3, 0.0), (10.0, 0.0), 0.1)
        assert 0.0 < u <= 0.3 and abs(w) <= 1.0


def test_priority_picks_oa_when_blocked(poses) -> None:  # type: ignore[no-untyped-def]
    nav = PriorityNavigator(sonar_poses=poses)
    r = [5.0] * 16
    r[3] = r[4] = 0.4
    nav.step(r, (0.0, 0.0, 0.0), (5.0, 0.0), 0.1)
    assert nav.current == "OA"


def test_baselines_run_closed_loop() -> None:
    world = load_world("office")
    poses = params_for("p2dx").sonars
    ep = run_episode(world, PriorityNavigator(sonar_poses=poses), seed=0, noise=True, max_time=10.0)
    assert ep.metrics.distance > 1.0 and ep.metrics.collisions == 0
    ep = run_episode(world, SchemaNavigator(sonar_poses=poses), seed=0, noise=True, max_time=5.0)
    assert all(0.0 <= u <= 0.3 for u in ep.trace.u)
