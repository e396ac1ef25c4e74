"""Odometry corrections (control/localization.py): wall heading and distance scale."""

from __future__ import annotations

import math
import random

from control.localization import HeadingCorrector, HeadingFixConfig


def test_distance_scale_from_a_wall_ahead() -> None:
    rng = random.Random(1)
    hc = HeadingCorrector()
    k = 1.03  # odometry reports 3 % too much distance
    x_odom = 0.0
    hc.update((0.0, 0.0, 0.0))
    while x_odom < 4.5:
        x_odom += 0.03
        hc.update((x_odom, 0.0, 0.0))
        r = 4.2 - x_odom / k  # wall 4.2 m ahead of the front discs (true distance)
        hc.observe_front(r + rng.gauss(0, 0.02), r + rng.gauss(0, 0.02))
    assert abs(hc.scale - 1 / k) < 0.006
    assert abs(hc.pose[0] - x_odom / k) < 0.03  # the path is rescaled about the start


def test_no_scale_without_a_square_surface() -> None:
    hc = HeadingCorrector()
    for i in range(200):
        hc.update((0.03 * i, 0.0, 0.0))
        hc.observe_front(3.0 - 0.03 * i, 1.0)  # the two discs disagree: oblique surface
    assert hc.scale == 1.0


def _drive_with_drift(hc: HeadingCorrector, drift: float, metres: float, wall: float) -> float:
    """Straight along x at 0.03 m/step; the odometric heading drifts by ``drift`` rad/m, the
    true heading stays 0, and the wall fix sees a wall only for the first ``wall`` metres
    (noise 5 deg, seeded). Returns the corrected heading error at the end (rad)."""
    rng = random.Random(3)
    th_odom = x = 0.0
    hc.update((0.0, 0.0, 0.0))
    while x < metres:
        x += 0.03
        th_odom += drift * 0.03
        hc.update((x, 0.0, th_odom))  # (position increment is tiny next to the heading error)
        if x < wall:
            # the sonars see the TRUE heading relative to the wall (0), plus noise
            hc.observe_wall(rng.gauss(0.0, math.radians(5.0)))
    return abs(hc.pose[2])


def test_heading_drift_is_learned_from_wall_fixes_and_removed_between_walls() -> None:
    """1 deg/m drift: 15 m beside a wall teach the filter part of the drift (the random-walk
    term keeps it cautious); over the next 4 m without walls its heading error stays well
    below the complementary filter's, which lags the drift and then integrates all of it."""
    drift = math.radians(1.0)
    kf = HeadingCorrector()
    err_kf = _drive_with_drift(kf, drift, 19.0, 15.0)
    cf = HeadingCorrector(HeadingFixConfig(drift_cal=False))
    err_cf = _drive_with_drift(cf, drift, 19.0, 15.0)
    assert 0.3 * drift < kf.drift < 1.5 * drift
    assert err_cf > math.radians(3.0)  # 4 m x 1 deg/m, and its lag
    assert err_kf < 0.6 * err_cf
