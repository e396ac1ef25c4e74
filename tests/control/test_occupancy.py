"""control/occupancy.py: the online log-odds grid and its inverse sensor model per beam model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from control.occupancy import GridConfig, OccupancyGrid
from control.sonar_beam import MODELS
from protocol import params_for
from sim_firmware.sonar import SonarModel, SonarNoise

from .conftest import walls_world

HALF = 0.75  # corridor half-width (m)


def _corridor_grid(model: str) -> OccupancyGrid:
    """Drive (true pose = grid pose) along a 1.5 m corridor with the emulator's ring under
    ``model`` with its realistic noise (seeded)."""
    p = params_for("p2dx")
    world = walls_world([(-1.0, HALF, 12.0, HALF), (-1.0, -HALF, 12.0, -HALF)])
    ring = SonarModel(p, SonarNoise.realistic(model), np.random.default_rng(3), model=model)
    grid = OccupancyGrid(p.sonars, model, GridConfig(size=20.0, margin=2.0))
    for k in range(60):  # 0 .. 6 m, 0.1 m per sweep, slight weave
        x, th = 0.1 * k, 0.1 * math.sin(0.3 * k)
        grid.update((x, 0.0, th), ring.sweep(world, x, 0.0, th))
    return grid


@pytest.mark.parametrize("model", MODELS)
def test_corridor_walls_occupied_and_the_corridor_free(model: str) -> None:
    g = _corridor_grid(model)
    c = g.cfg.cell
    xs = np.arange(1.0, 5.0, c) + 0.5 * c
    # both walls, at the planner's 10 cm resolution (a wall between two cell rows; the single
    # ray samples a wall only where it meets it): any cell of the 3 x 3 around the wall point
    d3 = (-c, 0.0, c)
    for y in (HALF, -HALF):
        near = np.array([max(g.value_at(x + dx, y + dy) for dx in d3 for dy in d3) for x in xs])
        assert (near > g.cfg.occupied).mean() >= 0.85, model
    # the corridor's middle is free; nothing is learnt a metre behind the walls
    mid = np.array([g.value_at(x, y) for x in xs for y in (-0.3, 0.0, 0.3)])
    assert (mid < 0.0).mean() > 0.95, model  # seen free (the single ray: sometimes once)
    assert (mid < g.cfg.free).mean() > 0.8, model
    beyond = np.array([g.value_at(x, y) for x in xs for y in (-HALF - 1.0, HALF + 1.0)])
    assert (np.abs(beyond) > 0.0).mean() < 0.1, model


def test_a_missing_echo_clears_only_up_to_the_clear_limit() -> None:
    p = params_for("p2dx")
    g = OccupancyGrid(p.sonars, "cone", GridConfig(size=20.0))
    for _ in range(5):
        g.update((0.0, 0.0, 0.0), [5.0] * len(p.sonars))
    lim = g.clear_limit
    i, j = np.nonzero(g.log_odds < 0.0)
    x, y = g.centre_of(i, j)
    dist = np.hypot(x, y)  # from the robot centre; the discs sit up to 0.2 m off it
    assert dist.max() <= lim + 0.25
    assert (dist > lim - 0.3).sum() > 50
    assert not g.occupied_mask().any()


def test_memory_is_bounded_and_the_window_scrolls_keeping_what_it_still_covers() -> None:
    p = params_for("p2dx")
    cfg = GridConfig(size=50.0, margin=5.0)
    g = OccupancyGrid(p.sonars, "cone", cfg)
    assert g.log_odds.shape == (1000, 1000)
    assert g.nbytes + g._stamp.nbytes <= 50 * 2**20 / 5  # 8 MB for 50 m x 50 m at 5 cm
    g.add_segments(np.array([[1.0, -1.0, 1.0, 1.0]]))  # a wall at x = 1
    assert g.value_at(1.0, 0.0) > cfg.occupied
    moved = g.scroll_to(22.0, 0.0)  # 3 m from the east edge: re-centre on x = 22
    assert moved and g.log_odds.shape == (1000, 1000)
    assert g.x0 <= 22.0 - 24.9
    assert g.value_at(1.0, 0.0) > cfg.occupied  # still inside the window: kept
    for x in range(40, 200, 20):  # drive 200 m east: the wall leaves the window
        g.scroll_to(float(x), 0.0)
    assert g.log_odds.shape == (1000, 1000) and g.value_at(1.0, 0.0) == 0.0
    assert not g.occupied_mask().any()
