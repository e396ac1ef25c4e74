"""`.map` worlds in the emulator (world_from_map via load_world) and several robots in one world
(RobotObstacles views: rays, sonar and collisions see the other robots, never oneself)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from control.mapfile import MapFormatError
from protocol import params_for
from sim_firmware.laser import SimLaser
from sim_firmware.robot import SimRobot
from sim_firmware.world import HIT_ROBOT, RobotObstacles, World, load_world
from tests.conftest import MapWriter

MAP = """2D-Map
MinPos: 0 0
MaxPos: 0 0
NumPoints: 1
NumLines: 2
Resolution: 100
Cairn: RobotHome 0 0 0 "" ICON "home"
Cairn: Goal 3000 0 0 "" ICON "goal1"
LINES
-2000 1500 8000 1500
-2000 -1500 8000 -1500
DATA
6000 0
"""
P = params_for("p3dx-sh")


def test_map_world_walls_points_start_goal(map_file: MapWriter) -> None:
    w = load_world(map_file(MAP))
    assert w.name == "corridor" and w.start == (0.0, 0.0, 0.0) and w.goal == (3.0, 0.0)
    assert w.goals == {"goal1": (3.0, 0.0, 0.0)}
    assert w.n_segments == 2 + 2  # two LINES + the DATA point as a "+" of Resolution size
    d = w.raycast(np.zeros((3, 2)), np.array([math.pi / 2, -math.pi / 2, 0.0]), 32.0)
    assert d == pytest.approx([1.5, 1.5, 6.0])  # the vertical arm of the point's "+"


def test_malformed_map_refused_with_line_number(map_file: MapWriter) -> None:
    bad = MAP.replace("-2000 -1500 8000 -1500", "-2000 -1500 8000")
    with pytest.raises(MapFormatError, match=r"corridor\.map:11: expected a line"):
        load_world(map_file(bad))


def two_robots(gap: float) -> tuple[SimRobot, SimRobot]:
    base = World(np.array([[-5.0, 3.0, 5.0, 3.0]]))
    obs = RobotObstacles()
    r1 = SimRobot(base.shared(obs, 1).with_start((0.0, 0.0, 0.0)), P)
    r2 = SimRobot(base.shared(obs, 2).with_start((0.0, gap, 0.0)), P)
    obs.add(1, r1, P.radius)
    obs.add(2, r2, P.radius)
    return r1, r2


def test_each_robot_sees_the_other_not_itself() -> None:
    r1, r2 = two_robots(1.0)
    d, hit = r1.world.raycast_ex(np.array([[0.0, 0.0]]), np.array([math.pi / 2]), 10.0)
    assert hit[0] == HIT_ROBOT and d[0] == pytest.approx(0.75, abs=1e-9)  # 1 m - radius
    d2, hit2 = r2.world.raycast_ex(np.array([[0.0, 1.0]]), np.array([math.pi / 2]), 10.0)
    assert hit2[0] == 0 and d2[0] == pytest.approx(2.0)  # robot 2 sees the wall, not itself
    # sonar 0 (left, 90 deg, at y = 0.136) of robot 1: robot 2's edge, not the wall at 3 m
    s1 = r1.sonar_ranges()
    assert s1[0] == pytest.approx(1.0 - 0.136 - P.radius, abs=0.01)
    assert r2.sonar_ranges()[0] == pytest.approx(3.0 - 1.0 - 0.136, abs=0.01)
    laser = SimLaser()
    scan = laser.scan(r1.world, *r1.true_pose)
    assert scan[180] == pytest.approx(0.75, abs=0.01)  # +90 deg reading (polygon edge)


def test_robots_collide_with_each_other() -> None:
    r1, r2 = two_robots(1.0)
    r1.set_true_pose(0.0, 0.0, math.pi / 2)  # face robot 2
    for _ in range(300):
        r1.command(0.5, 0.0)
        r1.step(0.01)
    x1, y1, _ = r1.true_pose
    x2, y2, _ = r2.true_pose
    assert math.hypot(x2 - x1, y2 - y1) >= 2 * P.radius * math.cos(math.pi / 12) - 1e-6
    assert r1.stalled and r1.collisions == 1 and y1 > 0.4  # drove up to robot 2, then stuck
