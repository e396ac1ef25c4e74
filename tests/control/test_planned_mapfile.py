"""A MobileRobots .map written here drives the planned navigator: the planner and MCL on it.

Needs ``control.mapfile`` (the .map parser, landing from another branch); skipped until then.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from control.navigator import NavigatorConfig
from control.outcome import judge_arrival
from control.planned import PlannedNavigator, map_arrays
from protocol import params_for
from sim_firmware.robot import SimRobot
from sim_firmware.world import World

mapfile = pytest.importorskip("control.mapfile")

# A 10 m x 3 m corridor (mm) with a wall across it that leaves a 1.2 m gap at the north side;
# the goal "Lab" is behind that wall, home at the west end.
CORRIDOR = """2D-Map
MinPos: 0 0
MaxPos: 10000 3000
NumPoints: 2
NumLines: 5
Resolution: 20
Cairn: RobotHome 1000 1000 0 "" ICON "home"
Cairn: Goal 8000 1000 0 "" ICON "Lab"
LINES
0 0 10000 0
0 3000 10000 3000
0 0 0 3000
10000 0 10000 3000
5000 0 5000 1800
DATA
5000 900
5000 1500
"""


def test_a_map_file_loads_and_the_planned_navigator_plans_and_localises_on_it(
    tmp_path: object,
) -> None:
    md = mapfile.parse_map(CORRIDOR, "corridor.map")
    seg, pts = map_arrays(md)
    assert seg.shape == (5, 4) and pts.shape == (2, 2)
    home, goal = md.home, md.goals["Lab"][:2]
    assert home == pytest.approx((1.0, 1.0, 0.0)) and goal == pytest.approx((8.0, 1.0))
    world = World(segments=seg, start=home, goal=goal, name="corridor.map")
    p = params_for("p2dx")
    sim = SimRobot(world, p, seed=5, noise=True, sonar_model="cone")
    wrong = (home[0] + 0.5, home[1] + 0.5, home[2] - math.radians(15.0))
    nav = PlannedNavigator(
        NavigatorConfig(sonar_model="cone"), sonar_poses=p.sonars, map_data=md, initial_pose=wrong
    )
    nav.reset()
    outcome, ys = None, []
    for _ in range(900):
        u, w, d = nav.step(list(sim.sonar_ranges()), sim.odom_pose, goal, 0.1)
        if len(ys) == 1:  # the first plan, on the map: through the gap at the north side
            assert d.path and max(y for _, y in d.path) > 1.9
        j = judge_arrival(math.dist(d.pose[:2], goal), d.pose_cov, 0.25)
        if j is not None:
            outcome = j.outcome
            break
        sim.command(u, w)
        sim.step(0.1)
        ys.append(sim.true_pose[1])
    assert outcome == "reached"
    assert math.dist(sim.true_pose[:2], goal) <= 0.25
    assert max(ys) > 1.9 and sim.collisions == 0
    assert np.hypot(*(np.subtract(d.pose[:2], sim.true_pose[:2]))) < 0.1
