from __future__ import annotations

import math

from control.memory import DeadEndMemory


def test_u_turn_with_blocked_front_is_remembered() -> None:
    m = DeadEndMemory()
    # drive 1 m east, blocked, turn on the spot by 180 deg
    for k in range(10):
        m.update((0.1 * k, 0.0, 0.0), 2.0, 0.1)
    new = [m.update((1.0, 0.0, math.pi * k / 29), 0.3, 0.1) for k in range(30)]
    assert sum(new) == 1 and len(m.points) == 1
    assert new.index(True) >= 24  # only once the heading has reversed by > 150 deg
    # heading back west at (-2, 0): the goal bearing "behind" (east) points at it
    assert m.blocks((-2.0, 0.0, math.pi), math.pi)  # goal bearing behind: towards it
    assert not m.blocks((-2.0, 0.0, math.pi), 0.0)  # straight ahead (west) is free
    assert not m.blocks((1.0, 0.2, 0.0), 0.0)  # at the dead end itself: U-turn under way


def test_no_dead_end_without_blocked_front() -> None:
    m = DeadEndMemory()
    for k in range(40):
        m.update((0.0, 0.0, math.pi * k / 39), 3.0, 0.1)
    assert not m.points


def test_a_dead_end_beyond_the_goal_is_not_in_the_way() -> None:
    """A remembered dead end blocks a goal bearing only if it lies before the goal: in the
    room behind a dead-end corridor the goal is nearer than the corridor's end beyond it."""
    m = DeadEndMemory()
    m.add(3.0, 0.0)
    pose = (0.0, 0.0, 0.0)
    assert m.blocks(pose, 0.0)  # no goal distance: the old question
    assert m.blocks(pose, 0.0, 5.0)  # goal beyond the dead end: the way leads into it
    assert not m.blocks(pose, 0.0, 2.0)  # goal before it: nothing in the way
