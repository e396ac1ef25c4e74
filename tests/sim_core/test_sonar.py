"""Sonar ring: geometry in the office world, max range, seeded noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol import params_for
from sim_firmware.sonar import SonarModel, SonarNoise
from sim_firmware.world import World, load_world

PARAMS = params_for("p3dx-sh")
OFFICE = load_world("office")
HALF = math.radians(7.5)  # half of the 15 deg cone; 5 rays at 0, ±3.75, ±7.5 deg


def expected_office_start() -> list[float]:
    """Hand geometry at the start pose (0, 0, 0): walls y = ±0.7 and x = -1, box x >= 2."""
    out = []
    for s in PARAMS.sonars:
        best = math.inf
        for off in np.linspace(-HALF, HALF, 5):
            a = s.heading + off
            c, n = math.cos(a), math.sin(a)
            cands = []
            if n > 1e-12:
                cands.append((0.7 - s.y) / n)  # north wall
            if n < -1e-12:
                cands.append((-0.7 - s.y) / n)  # south wall (x < 3.5 here)
            if c < -1e-12:
                cands.append((-1.0 - s.x) / c)  # west end
            if c > 1e-12:  # obstacle west face x = 2, y in [-0.45, -0.05]
                t = (2.0 - s.x) / c
                if -0.45 <= s.y + t * n <= -0.05:
                    cands.append(t)
            best = min(best, *cands) if cands else best
        out.append(min(best, 5.0))
    return out


def test_office_start_ranges_match_hand_geometry() -> None:
    model = SonarModel(PARAMS)
    ranges = model.sweep(OFFICE, *OFFICE.start)
    assert ranges.shape == (16,)
    np.testing.assert_allclose(ranges, expected_office_start(), atol=1e-9)
    # Lateral discs (±90 deg) at y = ±0.136 see the corridor walls at 0.7 m.
    for i in (0, 7, 8, 15):
        assert ranges[i] == pytest.approx(0.7 - 0.136)
    assert ranges[4] == pytest.approx((2.0 - 0.166) / math.cos(math.radians(2.5)))


def test_office_start_with_noise_within_noise() -> None:
    noise = SonarNoise(range_sigma=0.01)
    model = SonarModel(PARAMS, noise, np.random.default_rng(0))
    sweeps = np.array([model.sweep(OFFICE, *OFFICE.start) for _ in range(400)])
    np.testing.assert_allclose(sweeps.mean(axis=0), expected_office_start(), atol=0.003)
    assert sweeps.std(axis=0) == pytest.approx(np.full(16, 0.01), rel=0.15)


def test_nothing_in_range_gives_max_range() -> None:
    big = World(np.array([[-50, -50, 50, -50], [50, -50, 50, 50]], dtype=float))
    ranges = SonarModel(PARAMS).sweep(big, 0.0, 0.0, 0.3)
    np.testing.assert_array_equal(ranges, np.full(16, PARAMS.sonar_max_range))


def test_rotated_pose_and_single_ray() -> None:
    # Facing north in the corridor-like office start: front discs see the north wall.
    model = SonarModel(PARAMS, rays_per_cone=1)
    r = model.sweep(OFFICE, 0.0, 0.0, math.pi / 2)
    s3 = PARAMS.sonars[3]  # (0.166, 0.027) at 10 deg -> world heading 100 deg
    x_world = -s3.y  # transducer at (-0.027, 0.166)
    assert x_world < 0
    assert r[3] == pytest.approx((0.7 - s3.x) / math.cos(math.radians(10)))


def test_specular_miss_at_grazing_incidence() -> None:
    wall = World(np.array([[-10.0, 1.0, 10.0, 1.0]]))  # y = 1
    noise = SonarNoise(specular_angle=math.radians(60))
    model = SonarModel(PARAMS, noise, np.random.default_rng(0))
    r = model.sweep(wall, 0.0, 0.0, 0.0)
    assert r[0] == pytest.approx(1.0 - 0.136)  # normal incidence: echo
    # Disc 2 at 30 deg: rays 22.5-37.5 deg from the wall, i.e. incidence 52.5-67.5 deg.
    r2 = (1.0 - PARAMS.sonars[2].y) / math.sin(math.radians(37.5))
    assert r[2] == pytest.approx(r2)  # only the rays within 60 deg echo
    assert r[3] == PARAMS.sonar_max_range  # disc 3 at 10 deg: all rays beyond 60 deg: lost
    assert SonarModel(PARAMS).sweep(wall, 0.0, 0.0, 0.0)[3] < 5.0  # echoes without specular


def test_dropouts_rate_and_seeded_determinism() -> None:
    noise = SonarNoise(range_sigma=0.02, dropout=0.2)
    a = SonarModel(PARAMS, noise, np.random.default_rng(42))
    b = SonarModel(PARAMS, noise, np.random.default_rng(42))
    c = SonarModel(PARAMS, noise, np.random.default_rng(43))
    ra = np.array([a.sweep(OFFICE, 0.0, 0.0, 0.0) for _ in range(300)])
    rb = np.array([b.sweep(OFFICE, 0.0, 0.0, 0.0) for _ in range(300)])
    rc = np.array([c.sweep(OFFICE, 0.0, 0.0, 0.0) for _ in range(300)])
    np.testing.assert_array_equal(ra, rb)
    assert not np.array_equal(ra, rc)
    lateral = ra[:, [0, 7, 8, 15]]
    assert np.mean(lateral == PARAMS.sonar_max_range) == pytest.approx(0.2, abs=0.04)
    assert ra.max() <= PARAMS.sonar_max_range
    assert ra.min() >= 0.0


def test_noise_requires_rng_and_peoplebot_ring() -> None:
    with pytest.raises(ValueError, match="rng"):
        SonarModel(PARAMS, SonarNoise(dropout=0.1))
    pb = params_for("peoplebot-sh")
    assert SonarModel(pb).sweep(OFFICE, 0.0, 0.0, 0.0).shape == (32,)
