"""control/planner.py: A* on the inflated grid, the dead-end detour, replanning, slices."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench.planned import trap_world
from control.occupancy import GridConfig, OccupancyGrid
from control.planner import PlannerConfig, Replanner, Search, cost_grid, remaining_length


def _grid(segments: np.ndarray) -> OccupancyGrid:
    g = OccupancyGrid([], "ray", GridConfig(size=40.0))
    g.add_segments(segments)
    return g


def _length(path: list[tuple[float, float]]) -> float:
    p = np.asarray(path)
    return float(np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1])).sum())


def test_the_planner_takes_the_detour_around_a_dead_end_trap() -> None:
    """The corridor straight at the goal is closed 0.2 m before the goal room: the path goes up
    the side branch, along the parallel corridor and down into the room, clear of the walls."""
    world = trap_world(0)
    assert world.goal is not None
    g = _grid(world.segments)
    rp = Replanner()
    rp.plan([g], world.start[:2], world.goal)
    assert rp.found
    path = rp.path
    assert max(y for _, y in path) > 3.0  # through the parallel corridor (y 3 .. 4.5)
    assert math.dist(path[-1], world.goal) < 1e-9
    clear = min(world.clearance(x, y) for x, y in path[1:-1])
    assert clear >= PlannerConfig().lethal - 0.05  # never inside the lethal inflation
    # not much longer than the shortest route (~17 m: 3 up, 8 across, 4 down, 2 in)
    assert 15.0 < _length(path) < 1.3 * 17.0


def test_unknown_cells_are_passable_and_a_wall_seen_later_triggers_a_replan() -> None:
    """The corridor's closed end and the room's wall behind it not yet seen: the plan runs
    straight through the unknown end of the corridor; when those walls appear on the path,
    the replanner plans again (after min_period) and the new path leaves through the side
    branch."""
    world = trap_world(0)
    assert world.goal is not None
    seg = world.segments
    vertical = np.abs(seg[:, 0] - seg[:, 2]) < 1e-9
    end = vertical & ((np.abs(seg[:, 0] - 8.0) < 1e-6) | (np.abs(seg[:, 0] - 8.2) < 1e-6))
    g = _grid(seg[~end])
    cfg = PlannerConfig()
    rp = Replanner(cfg)
    rp.step([g], (0.0, 0.0), world.goal, 0.1)
    while rp.search is not None:
        rp.step([g], (0.0, 0.0), world.goal, 0.1)
    first = list(rp.path)
    assert rp.found and max(abs(y) for _, y in first) < 0.6  # straight along the trap
    g.add_segments(seg[end])  # the closed end is seen
    for _ in range(round(cfg.min_period / 0.1) + 1 + 60):
        rp.step([g], (0.5, 0.0), world.goal, 0.1)
        if rp.plans > 1 and rp.search is None:
            break
    assert rp.plans == 2
    assert rp.found and max(y for _, y in rp.path) > 3.0
    wp = rp.waypoint((0.5, 0.0), world.goal)
    assert math.dist(wp, (0.5, 0.0)) <= cfg.lookahead + 0.15


def test_a_search_in_slices_finds_the_same_path_as_one_run() -> None:
    world = trap_world(1)
    assert world.goal is not None
    g = _grid(world.segments)
    cfg = PlannerConfig()
    cg = cost_grid([g], cfg, (-4.0, -8.0, 16.0, 4.0))
    whole = Search(cg, world.start[:2], world.goal, cfg.weight)
    assert whole.run(10**6)
    sliced = Search(cg, world.start[:2], world.goal, cfg.weight)
    rounds = 1
    while not sliced.run(300):
        rounds += 1
    assert rounds > 3
    assert sliced.result().path == whole.result().path
    assert whole.result().found and min(y for _, y in whole.result().path) < -3.0  # mirrored


def test_no_path_when_the_goal_is_walled_in() -> None:
    box = np.array([[4, -1, 6, -1], [6, -1, 6, 1], [6, 1, 4, 1], [4, 1, 4, -1]], dtype=float)
    g = _grid(box)
    rp = Replanner(PlannerConfig(max_expand=200_000))
    rp.plan([g], (0.0, 0.0), (5.0, 0.0))
    assert not rp.found and rp.path == []
    assert rp.waypoint((0.0, 0.0), (5.0, 0.0)) == (5.0, 0.0)  # no path: the goal itself


def test_a_door_closed_by_the_lethal_margin_is_retried_with_it_relaxed() -> None:
    """A 0.5 m gap (a door narrowed by the sonar's smear of its frame): with 0.2 m lethal
    margins on both sides nothing passes at 10 cm cells; the second search, with 0.1 m, goes
    through the gap (the only way to the goal)."""
    walls = np.array(
        [
            [2.0, -5.0, 2.0, -0.25],  # a wall across x = 2 with a gap y in (-0.25, 0.25)
            [2.0, 0.25, 2.0, 5.0],
            [-1.0, -5.0, 5.0, -5.0],  # closed box around it
            [-1.0, 5.0, 5.0, 5.0],
            [-1.0, -5.0, -1.0, 5.0],
            [5.0, -5.0, 5.0, 5.0],
        ]
    )
    g = _grid(walls)
    rp = Replanner(PlannerConfig(step_expand=10**6))
    rp.step([g], (0.0, 0.0), (4.0, 0.0), 0.1)  # first search: no path; the retry starts
    assert not rp.found and rp.fallback_used and rp.search is not None
    rp.step([g], (0.0, 0.0), (4.0, 0.0), 0.1)
    assert rp.found and all(abs(y) < 0.25 for x, y in rp.path if abs(x - 2.0) < 0.05)


def test_remaining_length_follows_the_path_from_the_nearest_point() -> None:
    path = [(0.0, 0.0), (4.0, 0.0), (4.0, 3.0)]  # 7 m, an L
    assert remaining_length(path, (0.0, 0.0)) == pytest.approx(7.0)
    assert remaining_length(path, (1.0, 0.5)) == pytest.approx(0.5 + 3.0 + 3.0)
    assert remaining_length(path, (4.5, 2.0)) == pytest.approx(0.5 + 1.0)  # on the second leg
    assert remaining_length(path, (4.0, 3.0)) == pytest.approx(0.0)
    assert remaining_length([(1.0, 1.0)], (1.0, 2.0)) == pytest.approx(1.0)
    assert remaining_length([], (1.0, 2.0)) == 0.0


def _replan_from(
    rp: Replanner, g: OccupancyGrid, pos: tuple[float, float], goal: tuple[float, float]
) -> None:
    """Step until the next periodic plan (``period`` s) is over."""
    plans = rp.plans
    for _ in range(round(rp.cfg.period / 0.1) + 200):
        rp.step([g], pos, goal, 0.1)
        if rp.plans > plans and rp.search is None:
            return
    raise AssertionError("no replan")


@pytest.mark.parametrize("hysteresis", [0.2, None])
def test_a_replan_keeps_the_route_in_hand_unless_it_is_clearly_worse(
    hysteresis: float | None,
) -> None:
    """A pillar between start and goal, the way above it a little shorter. A box seen later
    beside the way above makes it slightly dearer than the way below: with hysteresis the
    periodic replan keeps the way above (near-equal routes must not take turns: on the
    generated suites robots shuttled between two), without it switches. A wall that closes
    the way above switches in both cases."""
    goal = (6.0, 0.0)
    pillar = [
        (2.0, -1.2, 4.0, -1.2),
        (4.0, -1.2, 4.0, 0.8),
        (4.0, 0.8, 2.0, 0.8),
        (2.0, 0.8, 2.0, -1.2),
    ]
    g = _grid(np.array(pillar))
    rp = Replanner(PlannerConfig(hysteresis=hysteresis))
    rp.plan([g], (0.0, 0.0), goal)
    assert rp.found and max(y for _, y in rp.path) > 0.8  # above: the shorter way
    g.add_segments(np.array([(2.6, 1.95, 3.4, 1.95)]))  # a box beside the way above
    _replan_from(rp, g, (0.3, 0.2), goal)
    above = max(y for _, y in rp.path) > 0.8
    assert above == (hysteresis is not None), rp.path
    g.add_segments(np.array([(3.0, 0.8, 3.0, 4.0)]))  # the way above closed
    _replan_from(rp, g, (0.3, 0.2), goal)
    assert rp.found and min(y for _, y in rp.path) < -1.2  # below
