"""SimRobot: composition, battery, collision counter, sonar caching, reset."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol import params_for
from sim_firmware.robot import SimRobot
from sim_firmware.world import World, load_world

PARAMS = params_for("p3dx-sh")


def test_initial_state() -> None:
    r = SimRobot(load_world("office"), PARAMS, seed=0)
    assert r.true_pose == (0.0, 0.0, 0.0)
    assert r.odom_pose == (0.0, 0.0, 0.0)
    assert r.battery_v == pytest.approx(13.0)
    assert (r.v, r.w, r.stalled, r.bumped, r.collisions) == (0.0, 0.0, False, (0, 0), 0)
    assert r.sonar_ranges().shape == (16,)


def test_drive_collide_count_and_recover() -> None:
    wall = World(np.array([[1.5, -3.0, 1.5, 3.0], [-3.0, -3.0, -3.0, 3.0]]))
    r = SimRobot(wall, PARAMS, seed=0)
    r.command(0.5, 0.0)
    r.step(6.0)
    assert r.stalled and r.v == 0.0
    assert r.bumped == (1 << 2, 0)
    assert r.collisions == 1
    r.step(1.0)
    assert r.collisions == 1  # still the same contact
    r.command(-0.3, 0.0)
    r.step(2.0)
    assert not r.stalled and r.bumped == (0, 0)
    r.command(0.5, 0.0)
    r.step(6.0)
    assert r.collisions == 2
    assert r.stall_time > 0.0


def test_battery_sags_slowly_with_use() -> None:
    idle = SimRobot(load_world("empty"), PARAMS, seed=0)
    busy = SimRobot(load_world("empty"), PARAMS, seed=0)
    busy.command(0.5, 0.5)
    for _ in range(600):
        idle.step(0.1)
        busy.step(0.1)
    assert 12.9 < busy.battery_v < idle.battery_v < 13.0


def test_step_subdivision_matches_small_steps() -> None:
    a = SimRobot(load_world("empty"), PARAMS, seed=0)
    b = SimRobot(load_world("empty"), PARAMS, seed=0)
    for r in (a, b):
        r.command(0.4, 0.3)
    a.step(2.0)
    for _ in range(20):
        b.step(0.1)
    assert a.true_pose == pytest.approx(b.true_pose, abs=1e-9)
    assert a.time == pytest.approx(2.0)
    with pytest.raises(ValueError):
        a.step(-0.1)


def test_sonar_cached_until_next_step() -> None:
    r = SimRobot(load_world("office"), PARAMS, seed=2, noise=True)
    s1 = r.sonar_ranges()
    s1[0] = -1.0  # caller owns the returned array
    s2 = r.sonar_ranges()
    assert s2[0] != -1.0
    np.testing.assert_array_equal(s2, r.sonar_ranges())
    r.step(0.1)
    assert not np.array_equal(s2, r.sonar_ranges())


def test_reset_set_pose_and_halt() -> None:
    r = SimRobot(load_world("office"), PARAMS, seed=0)
    r.command(0.3, 0.2)
    r.step(3.0)
    odom = r.odom_pose
    r.set_true_pose(1.0, 0.2, math.pi)
    assert r.true_pose == (1.0, 0.2, math.pi)
    assert r.odom_pose == odom  # SIM_SET_POSE leaves odometry alone
    r.halt()
    assert (r.v, r.w, r.v_cmd, r.w_cmd) == (0.0, 0.0, 0.0, 0.0)
    r.reset(odometry=(0.0, 0.0, 0.0))
    assert r.true_pose == (0.0, 0.0, 0.0) and r.odom_pose == (0.0, 0.0, 0.0)


def test_wheel_velocities() -> None:
    r = SimRobot(load_world("empty"), PARAMS, seed=0)
    r.command(0.3, 0.5)
    r.step(5.0)
    left, right = r.wheel_velocities
    assert (left + right) / 2 == pytest.approx(r.v)
    assert (right - left) / PARAMS.wheel_base == pytest.approx(r.w)
