"""Odometry corrections (control/localization.py): wall heading and distance scale."""

from __future__ import annotations

import random

from control.localization import HeadingCorrector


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
