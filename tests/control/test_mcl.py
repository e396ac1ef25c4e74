"""control/mcl.py: sonar Monte Carlo localisation against a known map, per beam model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from control.mcl import LikelihoodField, SonarMCL
from control.navigator import FusedNavigator, NavigatorConfig
from control.outcome import position_sigma
from control.sonar_beam import MODELS
from protocol import params_for
from sim_firmware.robot import SimRobot
from sim_firmware.world import load_world


@pytest.mark.parametrize("model", MODELS)
def test_mcl_converges_from_a_start_1m_and_20deg_off(model: str) -> None:
    """Office world, emulator sonar of ``model`` and odometry with their realistic noise
    (seeded); the robot drives toward the goal with the fused navigator on raw odometry. MCL
    starts 1 m and 20 deg off the true start; after 25 s it is within 0.15 m and 8 deg (the
    Polaroid ring's sparse echoes leave ~6 deg of heading error at times), and its covariance
    says so."""
    world = load_world("office")
    assert world.goal is not None
    p = params_for("p2dx")
    sim = SimRobot(world, p, seed=4, noise=True, sonar_model=model)
    nav = FusedNavigator(NavigatorConfig(sonar_model=model), sonar_poses=p.sonars)
    mcl = SonarMCL(LikelihoodField(world.segments), p.sonars, model, seed=4)
    x, y, th = world.start
    a = math.radians(130.0)
    mcl.init((x + math.cos(a), y + math.sin(a), th - math.radians(20.0)))
    assert math.hypot(mcl.pose[0] - x, mcl.pose[1] - y) > 0.8
    for _ in range(250):
        ranges, odom = sim.sonar_ranges(), sim.odom_pose
        mcl.update(odom, ranges)
        u, w, _ = nav.step([float(r) for r in ranges], odom, world.goal, 0.1)
        sim.command(u, w)
        sim.step(0.1)
    tx, ty, tth = sim.true_pose
    ex, ey, eth = mcl.pose
    assert math.hypot(tx - ex, ty - ey) < 0.15
    assert abs(math.remainder(tth - eth, math.tau)) < math.radians(8.0)
    assert position_sigma(mcl.covariance) < 0.15
    assert mcl.cfg.n_min <= mcl.n < mcl.cfg.n_max  # KLD shrank the set once converged


def test_likelihood_field_is_the_distance_to_the_nearest_wall() -> None:
    lf = LikelihoodField(np.array([[0.0, 0.0, 4.0, 0.0]]), np.array([[2.0, 3.0]]), cap=1.0)
    d = lf.lookup(np.array([2.0, 2.0, 2.0, -5.0]), np.array([0.5, 2.6, 1.6, 0.0]))
    assert d[0] == pytest.approx(0.5, abs=0.05)
    assert d[1] == pytest.approx(0.4, abs=0.05)  # the DATA point
    assert d[2] == pytest.approx(1.0)  # capped
    assert d[3] == 1.0  # outside the raster


def test_no_update_without_motion_and_max_range_readings_carry_no_evidence() -> None:
    p = params_for("p2dx")
    lf = LikelihoodField(np.array([[-5.0, 1.0, 5.0, 1.0], [-5.0, -1.0, 5.0, -1.0]]))
    mcl = SonarMCL(lf, p.sonars, "cone", seed=1)
    mcl.init((0.0, 0.0, 0.0))
    assert mcl.update((0.0, 0.0, 0.0), [5.0] * 16)  # the first step always weighs
    w0 = mcl.wts.copy()
    np.testing.assert_allclose(w0, 1.0 / mcl.n)  # no echo anywhere: no evidence
    assert not mcl.update((0.01, 0.0, 0.0), [1.0] * 16)  # 1 cm: below update_dist
