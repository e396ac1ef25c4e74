"""Ray casting against hand-made geometry, and grid index == brute force."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from sim_firmware.world import World

WALL_X2 = np.array([[2.0, -1.0, 2.0, 1.0]])  # vertical wall x = 2, y in [-1, 1]


Make = Callable[[np.ndarray], World]


@pytest.fixture(params=[None, 0.3, 1.7], ids=["brute", "grid0.3", "grid1.7"])
def mk(request: pytest.FixtureRequest) -> Make:
    """Hand geometry is checked brute force and through grids of two cell sizes."""
    return lambda seg: World(seg, cell_size=request.param)


def cast(w: World, x: float, y: float, a: float, max_range: float = 10.0) -> float:
    return float(w.raycast(np.array([[x, y]]), np.array([a]), max_range)[0])


def test_perpendicular_wall(mk: Make) -> None:
    assert cast(mk(WALL_X2), 0.0, 0.0, 0.0) == pytest.approx(2.0)


@pytest.mark.parametrize("deg", [-25.0, -10.0, 5.0, 26.0])
def test_oblique_incidence(deg: float, mk: Make) -> None:
    a = math.radians(deg)
    assert cast(mk(WALL_X2), 0.0, 0.0, a) == pytest.approx(2.0 / math.cos(a))


def test_oblique_wall(mk: Make) -> None:
    w = mk(np.array([[1.0, -1.0, 3.0, 1.0]]))  # line x - y = 2
    assert cast(w, 0.0, 0.0, 0.0) == pytest.approx(2.0)
    assert cast(w, 0.0, 0.0, math.pi / 2) == math.inf
    assert cast(w, 0.0, 0.0, math.pi / 4) == math.inf  # parallel
    assert cast(w, 0.0, -0.5, -math.pi / 2) == math.inf


def test_segment_end_points(mk: Make) -> None:
    w = mk(WALL_X2)
    a_end = math.atan2(1.0, 2.0)
    assert cast(w, 0.0, 0.0, a_end) == pytest.approx(math.sqrt(5.0))
    assert cast(w, 0.0, 0.0, a_end + 1e-6) == math.inf


def test_ray_through_wall_joint_does_not_leak(mk: Make) -> None:
    box = np.array([[1, -1, 3, -1], [3, -1, 3, 1], [3, 1, 1, 1], [1, 1, 1, -1]], dtype=float)
    w = mk(box)
    assert cast(w, 0.0, 0.0, math.atan2(1.0, 1.0)) == pytest.approx(math.sqrt(2.0))
    assert cast(w, 2.0, 0.0, math.atan2(1.0, 1.0)) == pytest.approx(math.sqrt(2.0))  # corner
    assert cast(w, 2.0, 0.0, math.pi / 2) == pytest.approx(1.0)  # from inside


def test_no_hit_and_max_range(mk: Make) -> None:
    w = mk(WALL_X2)
    assert cast(w, 0.0, 0.0, math.pi) == math.inf
    assert cast(w, 0.0, 0.0, 0.0, max_range=1.5) == math.inf
    assert cast(w, 0.0, 0.0, 0.0, max_range=2.0) == pytest.approx(2.0)
    assert cast(w, 2.0, 0.0, 0.0) == pytest.approx(0.0)  # origin on the wall


def test_hit_index_and_shapes(mk: Make) -> None:
    w = mk(np.array([[2.0, -1.0, 2.0, 1.0], [-3.0, -1.0, -3.0, 1.0]]))
    d, idx = w.raycast_ex(np.zeros((3, 2)), np.array([0.0, math.pi, math.pi / 2]), 10.0)
    np.testing.assert_allclose(d, [2.0, 3.0, math.inf])
    np.testing.assert_array_equal(idx, [0, 1, -1])
    assert w.raycast(np.zeros((0, 2)), np.zeros(0), 5.0).shape == (0,)
    with pytest.raises(ValueError, match="rows"):
        w.raycast(np.zeros((2, 2)), np.zeros(3), 5.0)


def _random_world(rng: np.random.Generator, n: int) -> np.ndarray:
    p = rng.uniform(-8, 8, (n, 2))
    a = rng.uniform(-math.pi, math.pi, n)
    length = rng.uniform(0.05, 2.0, n)
    seg = np.c_[p, p + length[:, None] * np.c_[np.cos(a), np.sin(a)]]
    # Add axis-aligned walls on cell boundaries and a long diagonal.
    extra = [[-8, 0, 8, 0], [0, -8, 0, 8], [-8, -8, 8, 8], [1, 1, 1, 3], [1, 3, 4, 3]]
    return np.r_[seg, np.array(extra, dtype=float)]


@pytest.mark.parametrize(
    ("seed", "n", "cell"), [(1, 40, 0.5), (2, 300, None), (3, 300, 1.0), (4, 300, 0.1)]
)
def test_grid_equals_brute_force(seed: int, n: int, cell: float | None) -> None:
    rng = np.random.default_rng(seed)
    w = World(_random_world(rng, n), cell_size=cell)
    assert w._grid is not None
    m = 3000
    origins = rng.uniform(-10, 10, (m, 2))
    angles = rng.uniform(-math.pi, math.pi, m)
    # Axis-aligned rays from grid-boundary-aligned points stress the DDA.
    angles[::7] = rng.choice([0.0, math.pi / 2, math.pi, -math.pi / 2], len(angles[::7]))
    origins[::11] = np.round(origins[::11])
    for max_range in (0.5, 5.0, 100.0):
        dg, ig = w.raycast_ex(origins, angles, max_range)
        db, ib = w.raycast_ex(origins, angles, max_range, index=False)
        np.testing.assert_array_equal(np.isfinite(dg), np.isfinite(db))
        np.testing.assert_allclose(dg, db, rtol=1e-12, atol=1e-12)
        same = ig == ib
        # Different index only for equal distances (rays through shared points).
        np.testing.assert_allclose(dg[~same], db[~same])


def test_rays_from_outside_the_grid() -> None:
    rng = np.random.default_rng(4)
    w = World(_random_world(rng, 100), cell_size=0.8)
    origins = np.array([[-30.0, 0.3], [30.0, -0.2], [0.1, 40.0], [25.0, 25.0], [-30.0, 50.0]])
    angles = np.array([0.0, math.pi, -math.pi / 2, -3 * math.pi / 4, 0.0])
    np.testing.assert_allclose(
        w.raycast(origins, angles, 100.0), w.raycast(origins, angles, 100.0, index=False)
    )
