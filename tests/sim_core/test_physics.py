"""Kinematics (paper eq. 1) with limits, and disc-vs-wall collision."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol import params_for
from sim_firmware.physics import (
    CONTACT_SKIN,
    Body,
    Limits,
    bumper_bits,
    ramp,
    step_body,
    time_of_impact,
)
from sim_firmware.world import World, load_world

PARAMS = params_for("p3dx-sh")
LIMITS = Limits.from_params(PARAMS)
R = PARAMS.radius
EMPTY = load_world("empty")


def run(
    world: World, body: Body, v: float, w: float, t: float, dt: float, limits: Limits = LIMITS
) -> Body:
    for _ in range(round(t / dt)):
        body = step_body(body, world, v, w, dt, limits, R)
    return body


def test_limits_from_params() -> None:
    assert LIMITS.max_vel == PARAMS.max_vel
    assert LIMITS.trans_accel == pytest.approx(0.3)
    assert Limits.from_params(PARAMS, max_vel=0.5).max_vel == 0.5
    with pytest.raises(ValueError, match="trans_accel"):
        Limits.from_params(PARAMS, trans_accel=0.0)


def test_ramp_exact_integral() -> None:
    assert ramp(0.0, 0.3, 0.3, 0.6, 2.0) == pytest.approx((0.3, 0.15 + 0.3))
    assert ramp(0.3, 0.0, 0.3, 0.6, 1.0) == pytest.approx((0.0, 0.3 * 0.5 / 2))
    v, s = ramp(0.3, -0.3, 0.3, 0.6, 1.5)  # decel 0.5 s to 0, then accel 1 s to -0.3
    assert v == pytest.approx(-0.3)
    assert s == pytest.approx(0.075 - 0.15)


@pytest.mark.parametrize("dt", [0.01, 0.05, 0.1])
def test_straight_run_includes_acceleration_ramp(dt: float) -> None:
    # 0 -> 0.3 m/s at 0.3 m/s² takes 1 s (0.15 m), then 4 s at 0.3 m/s: 1.35 m in 5 s.
    b = run(EMPTY, Body(0.0, 0.0, 0.0), 0.3, 0.0, 5.0, dt)
    assert b.x == pytest.approx(1.35, abs=1e-9)
    assert b.y == pytest.approx(0.0, abs=1e-12)
    assert b.v == pytest.approx(0.3)
    b = run(EMPTY, b, 0.0, 0.0, 2.0, dt)  # decel 0.3 m/s²: 1 s, 0.15 m
    assert b.x == pytest.approx(1.5, abs=1e-9)
    assert b.v == 0.0


@pytest.mark.parametrize("dt", [0.01, 0.1])
def test_rotation_in_place(dt: float) -> None:
    w, a = 1.0, LIMITS.rot_accel
    t = 2.0
    b = run(EMPTY, Body(0.0, 0.0, 0.0), 0.0, w, t, dt)
    assert b.theta == pytest.approx(w * t - w * w / (2 * a), abs=1e-9)
    assert (b.x, b.y) == (0.0, 0.0)


@pytest.mark.parametrize("dt", [0.01, 0.1])
def test_constant_arc(dt: float) -> None:
    # Already at speed: a full circle of radius v / w returns to the start.
    w = 2 * math.pi / 12.0  # one turn in 12 s
    v = w  # radius 1 m
    b = run(EMPTY, Body(0.0, -1.0, 0.0, v, w), v, w, 12.0, dt)
    assert (b.x, b.y) == pytest.approx((0.0, -1.0), abs=1e-9)
    b = run(EMPTY, Body(0.0, -1.0, 0.0, v, w), v, w, 6.0, dt)
    assert (b.x, b.y) == pytest.approx((0.0, 1.0), abs=1e-9)
    assert abs(b.theta) == pytest.approx(math.pi)


def test_speed_limits_clamp() -> None:
    b = run(EMPTY, Body(-9.0, 0.0, 0.0), 10.0, 0.0, 8.0, 0.05)
    assert b.v == pytest.approx(PARAMS.max_vel)
    b = run(EMPTY, Body(0.0, 0.0, 0.0), 0.0, -100.0, 60.0, 0.1)
    assert b.w == pytest.approx(-PARAMS.max_rot_vel)
    slow = Limits.from_params(PARAMS, max_vel=0.2, max_rot_vel=0.1)
    b = run(EMPTY, Body(0.0, 0.0, 0.0), 1.0, 1.0, 3.0, 0.1, slow)
    assert (b.v, b.w) == pytest.approx((0.2, 0.1))


WALL = World(np.array([[2.0, -5.0, 2.0, 5.0]]))


def test_collision_stops_sets_stall_and_front_bumper() -> None:
    b = run(WALL, Body(0.0, 0.0, 0.0), 0.5, 0.0, 10.0, 0.1)
    assert b.stalled
    assert b.v == 0.0
    assert b.x == pytest.approx(2.0 - R - CONTACT_SKIN / 2, abs=1e-6)
    assert b.bumpers_front == 1 << 2  # centre segment
    assert b.bumpers_rear == 0


def test_back_away_from_contact_and_rear_bumper() -> None:
    b = run(WALL, Body(0.0, 0.0, 0.0), 0.5, 0.0, 10.0, 0.1)
    b = run(WALL, b, -0.3, 0.0, 1.0, 0.1)
    assert not b.stalled
    assert b.x < 2.0 - R - 0.1
    assert b.bumpers_front == 0
    # Reverse into the wall: rear bumpers, stall.
    b = run(WALL, Body(0.0, 0.0, 0.0), -0.5, 0.0, 5.0, 0.1)
    assert not b.stalled  # nothing behind
    b = run(WALL, Body(1.0, 0.0, math.pi), -0.5, 0.0, 10.0, 0.1)
    assert b.stalled
    assert b.bumpers_rear == 1 << 2
    assert b.bumpers_front == 0


def test_touching_wall_without_pushing_is_not_stalled() -> None:
    b = run(WALL, Body(0.0, 0.0, 0.0), 0.5, 0.0, 10.0, 0.1)
    b = run(WALL, b, 0.0, 0.0, 0.5, 0.1)
    assert not b.stalled
    assert b.bumpers_front == 1 << 2  # still pressed
    b = run(WALL, b, 0.0, 1.0, 0.5, 0.1)  # may rotate in contact
    assert b.theta > 0.2
    assert b.bumpers_front != 0


@pytest.mark.parametrize(("speed", "dt"), [(2.2, 0.1), (30.0, 0.1), (200.0, 0.5)])
def test_no_tunnelling_at_high_speed(speed: float, dt: float) -> None:
    fast = Limits.from_params(PARAMS, max_vel=speed, trans_accel=1e6, trans_decel=1e6)
    thin = World(np.array([[1.0, -1.0, 1.0, 1.0]]))
    b = run(thin, Body(0.0, 0.3, 0.0), speed, 0.0, 3.0, dt, fast)
    assert b.stalled
    assert b.x == pytest.approx(1.0 - R - CONTACT_SKIN / 2, abs=1e-6)


def test_grazing_end_point_and_corner() -> None:
    # Passing a wall end point at a lateral offset < R must stop on the end cap.
    stub = World(np.array([[2.0, 0.1, 2.0, 3.0]]))
    b = run(stub, Body(0.0, 0.0, 0.0), 1.0, 0.0, 5.0, 0.1)
    assert b.stalled
    assert math.hypot(b.x - 2.0, b.y - 0.1) == pytest.approx(R + CONTACT_SKIN / 2, abs=1e-6)
    assert b.bumpers_front == 1 << 1  # contact 23.6 deg to the left -> segment 1 (27 deg)
    far = World(np.array([[2.0, 0.3, 2.0, 3.0]]))
    b = run(far, Body(0.0, 0.0, 0.0), 1.0, 0.0, 5.0, 0.1)
    assert not b.stalled
    assert b.x > 3.0


def test_random_driving_never_penetrates() -> None:
    rng = np.random.default_rng(11)
    world = load_world("office")
    b = Body(0.0, 0.0, 0.0)
    for _ in range(3000):
        v = float(rng.uniform(-1.5, 2.2))
        w = float(rng.uniform(-3, 3))
        b = step_body(b, world, v, w, float(rng.choice([0.01, 0.05, 0.1])), LIMITS, R)
        assert world.clearance(b.x, b.y) >= R - 1e-9


def test_time_of_impact_cases() -> None:
    seg = World(np.array([[1.0, -1.0, 1.0, 1.0]])).segments_near(0.0, 0.0, math.inf)
    assert time_of_impact(seg, 0.0, 0.0, 2.0, 0.0, 0.25) == pytest.approx(0.375)
    assert time_of_impact(seg, 0.0, 0.0, -2.0, 0.0, 0.25) == math.inf
    assert time_of_impact(seg, 0.0, 2.0, 2.0, 0.0, 0.25) == math.inf


def test_bumper_bits_geometry() -> None:
    # §4.1 front segment centres 54, 27, 0, -27, -54 deg; rear the same + 180 deg.
    deg = np.radians
    assert bumper_bits(deg(np.array([54.0]))) == (1, 0)
    assert bumper_bits(deg(np.array([-54.0, 0.0]))) == (1 << 4 | 1 << 2, 0)
    assert bumper_bits(deg(np.array([80.0]))) == (1, 0)  # side: nearest front segment
    assert bumper_bits(deg(np.array([180.0]))) == (0, 1 << 2)
    assert bumper_bits(deg(np.array([234.0]))) == (0, 1)
    assert bumper_bits(deg(np.array([126.0]))) == (0, 1 << 4)


def test_random_driving_in_dense_grid_world_never_penetrates() -> None:
    rng = np.random.default_rng(12)
    p = rng.uniform(-6, 6, (600, 2))
    a = rng.uniform(-math.pi, math.pi, 600)
    seg = np.c_[p, p + rng.uniform(0.1, 1.0, (600, 1)) * np.c_[np.cos(a), np.sin(a)]]
    world = World(seg)
    assert world._grid is not None
    starts = [(x, y) for x, y in rng.uniform(-5, 5, (200, 2)) if world.clearance(x, y) > 0.4]
    for x, y in starts[:10]:
        b = Body(float(x), float(y), 0.0)
        for _ in range(300):
            v = float(rng.uniform(-1.0, 2.2))
            w = float(rng.uniform(-3, 3))
            b = step_body(b, world, v, w, 0.1, LIMITS, R)
            assert world.clearance(b.x, b.y) >= R - 1e-9
