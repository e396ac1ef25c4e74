"""control/planned.py: the planned navigator over the fused controllers, and the mode switch."""

from __future__ import annotations

import math

import pytest

from bench.planned import trap_world
from control.navigator import FusedNavigator, NavigatorConfig
from control.outcome import judge_arrival
from control.planned import PlannedDiagnostics, PlannedNavigator, make_navigator
from protocol import params_for
from sim_firmware.robot import SimRobot


def test_make_navigator_picks_the_mode() -> None:
    poses = params_for("p2dx").sonars
    assert type(make_navigator("paper", sonar_poses=poses)) is FusedNavigator
    assert isinstance(make_navigator("planned", sonar_poses=poses), PlannedNavigator)
    with pytest.raises(ValueError, match=r"unknown nav\.mode"):
        make_navigator("astar", sonar_poses=poses)
    with pytest.raises(ValueError, match="does not use a map"):
        make_navigator("paper", sonar_poses=poses, map_data=trap_world(0))


def _drive(nav: PlannedNavigator | FusedNavigator, model: str, max_time: float) -> tuple:
    """Run on the dead-end trap until judge_arrival ends the goal (as the daemon does)."""
    world = trap_world(0)
    assert world.goal is not None
    sim = SimRobot(world, params_for("p2dx"), seed=2, noise=True, sonar_model=model)
    nav.reset()
    outcome, diag, ys = None, None, []
    for _ in range(round(max_time / 0.1)):
        u, w, diag = nav.step(list(sim.sonar_ranges()), sim.odom_pose, world.goal, 0.1)
        est = diag.pose
        j = judge_arrival(math.dist(est[:2], world.goal), diag.pose_cov, 0.25)
        if j is not None:
            outcome = j.outcome
            break
        sim.command(u, w)
        sim.step(0.1)
        ys.append(sim.true_pose[1])
    true = math.dist(sim.true_pose[:2], world.goal)
    return outcome, true, diag, max(ys), sim.collisions


def test_planned_navigator_leaves_the_dead_end_and_reaches_the_goal_room() -> None:
    """No map: the grid learns the closed end, the planner sends the robot back and around
    through the parallel corridor; the goal ends by the estimate and the TRUE pose is within
    0.25 m, without contact. Diagnostics carry the path and the waypoint."""
    poses = params_for("p2dx").sonars
    nav = PlannedNavigator(NavigatorConfig(sonar_model="cone"), sonar_poses=poses)
    outcome, true, diag, y_max, contacts = _drive(nav, "cone", 150.0)
    assert outcome is not None and true <= 0.25
    assert y_max > 3.0 and contacts == 0
    assert isinstance(diag, PlannedDiagnostics) and diag.localizer == "odometry"
    assert diag.path and math.dist(diag.path[-1], trap_world(0).goal or (0, 0)) < 1e-6
    assert math.dist(diag.waypoint, diag.pose[:2]) < 1.5


def test_with_the_map_given_mcl_localises_from_a_wrong_start_and_plans_on_the_map() -> None:
    """The world given as a map, the initial pose 1 m and 20 deg off: MCL's pose drives the
    plan (the detour from the start, never into the trap's far end) and ends the goal."""
    world = trap_world(0)
    poses = params_for("p2dx").sonars
    x, y, th = world.start
    init = (x - 0.6, y + 0.8, th + math.radians(20.0))
    nav = PlannedNavigator(
        NavigatorConfig(sonar_model="polaroid"),
        sonar_poses=poses,
        map_data=world,
        initial_pose=init,
    )
    outcome, true, diag, y_max, contacts = _drive(nav, "polaroid", 120.0)
    assert outcome == "reached" and true <= 0.2
    assert diag.localizer == "mcl" and y_max > 3.0 and contacts == 0


def test_between_goals_the_planned_navigator_keeps_its_map_and_estimate() -> None:
    """As the daemon uses it: tracked while idle (the grid fills, the estimate follows the
    odometry), then a new goal keeps the grid and the pose instead of starting over."""
    world = trap_world(0)
    sim = SimRobot(world, params_for("p2dx"), seed=1, noise=False)
    nav = PlannedNavigator(sonar_poses=params_for("p2dx").sonars)
    sim.command(0.2, 0.0)
    for _ in range(20):
        est = nav.track(list(sim.sonar_ranges()), sim.odom_pose, 0.1)
        sim.step(0.1)
    assert nav.grid is not None and (nav.grid.log_odds > 0).any()
    assert math.dist(est[:2], sim.odom_pose[:2]) < 0.05
    filled = int((nav.grid.log_odds != 0).sum())
    nav.new_goal()
    assert world.goal is not None
    _, _, d = nav.step(list(sim.sonar_ranges()), sim.odom_pose, world.goal, 0.1)
    assert math.dist(d.pose[:2], sim.odom_pose[:2]) < 0.05
    assert int((nav.grid.log_odds != 0).sum()) >= filled


def test_on_a_map_an_odometry_reset_keeps_the_mcl_pose_not_the_initial_one() -> None:
    """The robot drives 2 m on the map, then its odometry restarts at (0, 0, 0) (a power
    cycle while the link was down): reset() starts the controllers, plan and grid over, but
    MCL's map-frame pose stays where the robot is, and keeps tracking in the new frame."""
    world = trap_world(0)
    sim = SimRobot(world, params_for("p2dx"), seed=3, noise=True, sonar_model="cone")
    nav = PlannedNavigator(
        NavigatorConfig(sonar_model="cone"),
        sonar_poses=params_for("p2dx").sonars,
        map_data=world,
        initial_pose=world.start,
    )
    sim.command(0.3, 0.0)
    for _ in range(70):
        nav.track(list(sim.sonar_ranges()), sim.odom_pose, 0.1)
        sim.step(0.1)
    moved = math.dist(sim.true_pose[:2], world.start[:2])
    assert moved > 1.8
    sim.command(0.0, 0.0)
    sim.reset_odometry()
    nav.reset()
    assert nav.initial_pose is not None
    assert math.dist(nav.initial_pose[:2], sim.true_pose[:2]) < 0.2
    sim.command(0.2, 0.0)
    for _ in range(30):
        est = nav.track(list(sim.sonar_ranges()), sim.odom_pose, 0.1)
        sim.step(0.1)
    assert math.dist(est[:2], sim.true_pose[:2]) < 0.2
    assert math.dist(est[:2], world.start[:2]) > moved


@pytest.mark.parametrize("mode", ["paper", "planned"])
def test_a_short_goal_passed_a_few_cm_off_is_turned_into_not_overshot(mode: str) -> None:
    """A goal 1.5 m down the office corridor and 0.3 m to the side: the planned path reaches it
    at an angle and passes 0.13-0.16 m off, outside the arrival radius; without the final
    approach CN carried the robot 7 m on down the corridor (4 of 4 seeds). Judged by truth."""
    from sim_firmware.lab.harness import run_episode
    from sim_firmware.world import load_world

    world = load_world("office")
    poses = params_for("p2dx").sonars
    for seed in (0, 1):
        nav = make_navigator(mode, sonar_poses=poses)
        ep = run_episode(world, nav, seed=seed, noise=True, max_time=30.0, goal=(1.5, 0.3))
        assert ep.outcome in ("reached", "reached_uncertain"), (mode, seed, ep.outcome)
        assert ep.metrics.success, (mode, seed, ep.metrics.final_goal_distance)
        assert ep.trace.t[-1] < 10.0  # about 6 s: no detour down the corridor


def test_a_single_ray_ring_plans_with_the_wider_margin_its_sharp_walls_allow() -> None:
    """A wall across the way with a 0.6 m gap: a lobe ring's planner (its walls smeared
    towards the robot) takes the gap, 0.3 m from each jamb; a single-ray ring's, whose walls
    lie where the echoes are, keeps the body 0.3 m off them and goes round the wall's end."""
    import numpy as np

    from control.occupancy import GridConfig, OccupancyGrid

    wall = np.array([[-3.0, 0.0, -0.3, 0.0], [0.3, 0.0, 3.0, 0.0]])
    grid = OccupancyGrid([], "ray", GridConfig(size=20.0))
    grid.add_segments(wall)
    poses = params_for("p2dx").sonars
    widest = {}
    for model in ("cone", "ray"):
        nav = PlannedNavigator(NavigatorConfig(sonar_model=model), sonar_poses=poses)
        nav.replanner.plan([grid], (0.0, -1.5), (0.0, 1.5))
        assert nav.replanner.found
        widest[model] = max(abs(x) for x, _ in nav.replanner.path)
    assert widest["cone"] < 0.3  # through the gap
    assert widest["ray"] > 3.0  # round the end
