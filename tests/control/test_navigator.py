"""FusedNavigator extensions beyond the paper (control/README.md): the goal seeker leaves the
fusion toward a known dead end; repeated stuck escapes turn further."""

from __future__ import annotations

import math

from control.navigator import FusedNavigator, NavigatorConfig
from protocol import params_for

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
