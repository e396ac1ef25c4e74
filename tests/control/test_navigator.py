"""FusedNavigator extensions beyond the paper (control/README.md): the goal seeker leaves the
fusion toward a known dead end; repeated stuck escapes turn further."""

from __future__ import annotations

import math

import pytest

from control.navigator import FusedNavigator, NavigatorConfig
from protocol import params_for
from sim_firmware.lab.harness import run_episode
from sim_firmware.lab.worldgen import generate_world

from .conftest import Segment, emulator_sonar, walls_world

POSES = params_for("p2dx").sonars


def _sweep(walls: list[Segment]) -> list[float]:
    return emulator_sonar().sweep(walls_world(walls), 0.0, 0.0, 0.0).tolist()


CORRIDOR = [(-10.0, 0.6, 10.0, 0.6), (-10.0, -0.6, 10.0, -0.6)]


def test_goal_seeker_leaves_the_fusion_toward_a_remembered_dead_end() -> None:
    """In a corridor with the goal straight ahead, GS is active; with a dead end remembered
    on the goal bearing it is not, while the corridor controller stays active."""
    ranges = _sweep(CORRIDOR)
    active = {}
    for remembered in (False, True):
        nav = FusedNavigator(sonar_poses=POSES)
        nav.reset()
        if remembered:
            nav.memory.add(3.0, 0.0)
        for _ in range(3):
            _, _, diag = nav.step(ranges, (0.0, 0.0, 0.0), (6.0, 0.0), 0.1)
        active[remembered] = {n: c.active for n, c in diag.controllers.items()}
    assert active[False]["GS"] and active[False]["CN"]
    assert not active[True]["GS"] and active[True]["CN"] and active[True]["OA"]
    off = FusedNavigator(NavigatorConfig(dead_end_gs_off=False), sonar_poses=POSES)
    off.reset()
    off.memory.add(3.0, 0.0)
    _, _, diag = off.step(ranges, (0.0, 0.0, 0.0), (6.0, 0.0), 0.1)
    assert diag.controllers["GS"].active


def test_a_dead_end_remembered_beyond_the_goal_leaves_the_goal_seeker_on() -> None:
    """The same corridor, the goal 2 m ahead: a dead end remembered 3 m ahead is beyond the
    goal and leaves GS in the fusion; one 1.5 m ahead is in the way and takes it out."""
    ranges = _sweep(CORRIDOR)
    active = {}
    for spot in (3.0, 1.5):
        nav = FusedNavigator(sonar_poses=POSES)
        nav.reset()
        nav.memory.add(spot, 0.0)
        for _ in range(3):
            _, _, diag = nav.step(ranges, (0.0, 0.0, 0.0), (2.0, 0.0), 0.1)
        active[spot] = diag.controllers["GS"].active
    assert active[3.0] and not active[1.5]


@pytest.mark.parametrize("model", ["cone", "ray"])
def test_the_goal_room_behind_a_dead_end_is_entered_and_the_goal_reached(model: str) -> None:
    """A generated trap (goal in the room behind the dead end the start corridor points into):
    the robot U-turns at the dead end, takes the detour into the room, and there, with the
    dead end remembered just beyond the goal, still closes in (before: it circled the goal
    0.2-0.3 m off until the time limit). Success is the true pose."""
    world = generate_world(17003, family="trap")
    ep = run_episode(
        world,
        FusedNavigator(NavigatorConfig(sonar_model=model), sonar_poses=POSES),
        seed=3,
        noise=True,
        max_time=240.0,
        record_diagnostics=False,
        sonar_model=model,
    )
    assert ep.outcome != "timeout" and ep.metrics.success and ep.metrics.collisions == 0


def test_stuck_again_at_the_same_spot_turns_longer_up_to_a_cap() -> None:
    """Odometry frozen in front of a wall 0.35 m ahead: after 3 s the escape turns for
    escape_time (2 s); stuck again at the same spot, for 2x, then 3x, then 3x again."""
    ranges = _sweep([*CORRIDOR, (0.55, -0.6, 0.55, 0.6)])
    cfg = NavigatorConfig()
    nav = FusedNavigator(cfg, sonar_poses=POSES)
    nav.reset()
    w = [nav.step(ranges, (0.0, 0.0, 0.0), (6.0, 0.0), 0.1)[1] for _ in range(400)]
    runs: list[int] = []
    k = 0
    for v in [*w, 0.0]:
        if abs(abs(v) - cfg.escape_w) < 1e-12:
            k += 1
        elif k:
            runs.append(k)
            k = 0
    n = round(cfg.escape_time / 0.1)
    assert cfg.stuck_turns == 3
    assert runs[:4] == [1 + n, 1 + 2 * n, 1 + 3 * n, 1 + 3 * n]  # the detecting step turns too
    assert math.isclose(nav.memory.points[0][0], 0.5)
