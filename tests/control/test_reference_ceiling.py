"""bench.reference_ceiling: references snapped to the world's true wall directions, only while
it is active (a lab diagnostic; control/README, eighteenth round)."""

from __future__ import annotations

import contextlib
import math

import pytest

import sim_firmware.lab.harness as harness
from bench.reference_ceiling import snap, snapped_references, wall_directions
from bench.table1 import ODOMETRY, _world, navigators
from control import localization
from sim_firmware.lab.harness import run_episode

GRID = 0.5 * math.pi


def test_snap_takes_the_nearest_direction_modulo_the_grid() -> None:
    dirs = [math.radians(30.0), math.radians(-100.0)]
    assert math.degrees(snap(math.radians(123.0), dirs, GRID)) == pytest.approx(120.0)
    assert math.degrees(snap(math.radians(-12.0), dirs, GRID)) == pytest.approx(-10.0)
    assert snap(0.3, [], GRID) == 0.3


def test_short_segments_are_not_walls() -> None:
    segs = [(0.0, 0.0, 3.0, 0.0), (1.0, 1.0, 1.3, 1.4), (0.0, 0.0, 0.0, -2.0)]
    assert [math.degrees(a) for a in wall_directions(segs)] == pytest.approx([0.0, -90.0])


def _first_reference_error(world_seed: int, snapped: bool) -> float:
    """deg: the first reference's distance to a true wall direction (rotated world, start
    turned off the walls, realistic odometry, 10 s)."""
    world = _world("rotated", 17000 + world_seed)
    nav = navigators("cone", None)["fused"](world)
    with snapped_references("first") if snapped else contextlib.nullcontext():
        run_episode(
            world, nav, seed=world_seed, noise=True, record_diagnostics=False,
            sonar_model="cone", odometry=ODOMETRY["realistic"], max_time=10.0,
        )  # fmt: skip
    (first,) = [d for d in nav.localizer.dirs if d.established]  # one reference in 10 s
    walls = wall_directions(world.segments)
    return min(abs(math.degrees(localization._wrap_grid(first.beta - w, GRID))) for w in walls)


def test_the_first_reference_is_set_on_a_true_wall_only_while_active() -> None:
    # rotated17-2 starts 119 deg off its walls: the start turn's wheelbase error is in the
    # learned reference (1.4 deg), and snapped it is exact
    assert _first_reference_error(2, snapped=False) > 0.5
    original = (harness._sim_robot, localization.HeadingCorrector._candidate)
    assert _first_reference_error(2, snapped=True) < 1e-9
    assert (harness._sim_robot, localization.HeadingCorrector._candidate) == original
    with pytest.raises(ValueError, match="references 'some'"), snapped_references("some"):
        pass
