"""Odometry error model: exact with noise off, seeded and bounded with noise on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol import params_for
from sim_firmware.odometry import OdometryError, OdometryNoise
from sim_firmware.robot import SimRobot
from sim_firmware.world import load_world

PARAMS = params_for("p3dx-sh")


def drive(robot: SimRobot, seed: int = 5, steps: int = 600) -> None:
    rng = np.random.default_rng(seed)
    for k in range(steps):
        if k % 20 == 0:
            robot.command(float(rng.uniform(-0.2, 0.6)), float(rng.uniform(-0.8, 0.8)))
        robot.step(0.1)


def test_zero_error_with_noise_off() -> None:
    robot = SimRobot(load_world("empty"), PARAMS, seed=1, noise=False)
    drive(robot)
    assert robot.distance > 5.0
    np.testing.assert_allclose(robot.odom_pose, robot.true_pose, atol=1e-9)


def test_seeded_reproducible_and_nonzero_with_noise() -> None:
    def final(seed: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
        r = SimRobot(load_world("empty"), PARAMS, seed=seed, noise=True)
        drive(r)
        return r.odom_pose, r.true_pose

    a, b, c = final(3), final(3), final(4)
    assert a == b
    assert a != c
    odom, true = a
    err = math.hypot(odom[0] - true[0], odom[1] - true[1])
    assert 1e-4 < err < 1.0


def test_systematic_scale_and_drift() -> None:
    noise = OdometryNoise(distance_scale=0.05, drift=0.01)
    odo = OdometryError(noise, np.random.default_rng(9))
    for _ in range(100):
        odo.update(0.1, 0.0)  # 10 m straight
    length = 10.0 * odo.distance_factor
    assert odo.theta == pytest.approx(10.0 * odo.drift_per_m)
    half = odo.theta / 2  # constant drift: an arc, chord = length * sinc(theta / 2)
    assert math.hypot(odo.x, odo.y) == pytest.approx(length * math.sin(half) / half)
    assert odo.distance_factor != 1.0


def test_wheel_travel_and_reset() -> None:
    odo = OdometryError(OdometryNoise(), np.random.default_rng(0), wheel_base=0.4)
    odo.update(1.0, 0.0)
    odo.update(0.0, math.pi / 2)
    assert odo.left == pytest.approx(1.0 - 0.2 * math.pi / 2)
    assert odo.right == pytest.approx(1.0 + 0.2 * math.pi / 2)
    assert odo.pose == pytest.approx((1.0, 0.0, math.pi / 2))
    odo.reset((0.0, 0.0, 0.0))
    assert odo.pose == (0.0, 0.0, 0.0)
