from __future__ import annotations

import numpy as np

from sim_firmware.lab.worldgen import generate_suite, generate_world, reachable, segments_from_grid


def test_deterministic_and_reachable() -> None:
    a, b = generate_world(7), generate_world(7)
    assert np.array_equal(a.segments, b.segments) and a.goal == b.goal and a.start == b.start
    assert a.goal is not None
    # start and goal are free for the 0.25 m disc; walls enclose the world
    assert not a.collides(a.start[0], a.start[1], 0.25)
    assert not a.collides(a.goal[0], a.goal[1], 0.25)
    assert a.n_segments >= 4


def test_suite_of_50_distinct_worlds() -> None:
    ws = generate_suite(50, seed=2004)
    assert len(ws) == 50
    assert len({w.segments.tobytes() for w in ws}) == 50


def test_grid_segments_and_bfs() -> None:
    free = np.zeros((400, 400), dtype=bool)
    free[195:205, 190:230] = True  # 1.0 m x 4.0 m room around the origin
    seg = segments_from_grid(free)
    assert len(seg) == 4  # maximal merged edges of one rectangle
    assert reachable(free, (-0.5, 0.0), (2.5, 0.0), 0.25)
    free[195:205, 210:212] = False  # a wall across the room
    assert not reachable(free, (-0.5, 0.0), (2.5, 0.0), 0.25)
