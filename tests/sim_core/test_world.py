"""World model: bundled worlds, JSON format and loading errors, proximity queries."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sim_firmware.world import BUNDLED_WORLDS, World, WorldFormatError, load_world

# the office walls as reconstructed (docs/control-design.md §2), verbatim.
OFFICE_WALLS = [
    (-1.0, -0.7, -1.0, 0.7),
    (-1.0, 0.7, 7.8, 0.7),
    (9.2, 0.7, 10.6, 0.7),
    (10.6, -0.7, 10.6, 0.7),
    (-1.0, -0.7, 3.5, -0.7),
    (3.5, -0.7, 3.5, -1.7),
    (3.5, -1.7, 4.5, -1.7),
    (4.5, -1.7, 4.5, -0.7),
    (4.5, -0.7, 10.6, -0.7),
    (7.8, 0.7, 7.8, 4.8),
    (7.8, 6.2, 7.8, 8.0),
    (9.2, 0.7, 9.2, 8.0),
    (7.8, 8.0, 9.2, 8.0),
    (3.0, 4.0, 7.8, 4.0),
    (3.0, 4.0, 3.0, 7.0),
    (3.0, 7.0, 7.8, 7.0),
]
OFFICE_OBSTACLE = [
    (2.0, -0.45, 3.5, -0.45),
    (3.5, -0.45, 3.5, -0.05),
    (3.5, -0.05, 2.0, -0.05),
    (2.0, -0.05, 2.0, -0.45),
]


def test_office_is_exactly_the_control_notes_layout() -> None:
    w = load_world("office")
    assert w.name == "office"
    assert w.start == (0.0, 0.0, 0.0)
    assert w.goal == (5.0, 5.5)
    np.testing.assert_array_equal(w.segments, np.array(OFFICE_WALLS + OFFICE_OBSTACLE))


@pytest.mark.parametrize("name", BUNDLED_WORLDS)
def test_bundled_worlds_load_and_start_is_free(name: str) -> None:
    w = load_world(name)
    assert w.n_segments >= 4
    assert not w.collides(w.start[0], w.start[1], 0.25)


def test_corridor_is_1_4_m_wide() -> None:
    w = load_world("corridor")
    ranges = w.raycast([[0.0, 0.0], [0.0, 0.0]], [math.pi / 2, -math.pi / 2], 5.0)
    np.testing.assert_allclose(ranges, [0.7, 0.7])
    x0, _, x1, _ = w.bounds
    assert x1 - x0 > 20.0


def test_json_round_trip(tmp_path: Path) -> None:
    w = load_world("office")
    path = tmp_path / "copy.json"
    path.write_text(w.to_json())
    w2 = load_world(str(path))
    np.testing.assert_array_equal(w2.segments, w.segments)
    assert (w2.start, w2.goal, w2.name) == (w.start, w.goal, w.name)


def test_polygon_and_box_expansion() -> None:
    w = World.from_dict(
        {"polygons": [[[0, 0], [1, 0], [0, 1]]], "boxes": [[2, 2, 3, 4]], "start": [0.2, 0.2, 1.0]}
    )
    assert w.n_segments == 7
    assert w.goal is None
    assert w.start == (0.2, 0.2, 1.0)
    np.testing.assert_array_equal(w.segments[-1], [0, 1, 0, 0])  # polygon closed


def _write(tmp_path: Path, data: object) -> str:
    path = tmp_path / "bad_world.json"
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return str(path)


@pytest.mark.parametrize(
    ("data", "fragment"),
    [
        ("{ not json", "invalid JSON at line 1"),
        ([1, 2], "top level must be a JSON object"),
        ({"segments": [[0, 0, 1]]}, "'segments[0]'"),
        ({"segments": [[0, 0, 1, 1], [0, 0, "1", 2]]}, "'segments[1]'"),
        ({"segments": [[1, 1, 1, 1]]}, "zero-length"),
        ({"segments": {"a": 1}}, "field 'segments': expected a list"),
        ({"boxes": [[0, 0, -1, 1]]}, "'boxes[0]'"),
        ({"polygons": [[[0, 0], [1, 1]]]}, "'polygons[0]'"),
        ({"polygons": [[[0, 0], [1, 1], [2]]]}, "'polygons[0][2]'"),
        ({"start": [0, 0]}, "field 'start'"),
        ({"start": [0, 0, True]}, "field 'start'"),
        ({"goal": [0, "x"]}, "field 'goal'"),
        ({"wals": []}, "unknown field(s) ['wals']"),
        ({"format": 2}, "field 'format'"),
        ({"segments": [[0, 0, 1e999, 1]]}, "non-finite"),
    ],
)
def test_malformed_world_files_name_file_and_field(
    tmp_path: Path, data: object, fragment: str
) -> None:
    path = _write(tmp_path, data)
    with pytest.raises(WorldFormatError) as exc:
        load_world(path)
    assert path in str(exc.value)
    assert fragment in str(exc.value)
    assert isinstance(exc.value, ValueError)


def test_unknown_world_name_lists_bundled() -> None:
    with pytest.raises(ValueError, match="office, empty, corridor"):
        load_world("no-such-world")


def test_clearance_and_collides() -> None:
    w = World(np.array([[0.0, 0.0, 2.0, 0.0]]))
    assert w.clearance(1.0, 0.5) == pytest.approx(0.5)
    assert w.clearance(3.0, 0.0) == pytest.approx(1.0)  # beyond the end point
    assert w.collides(1.0, 0.2, 0.25)
    assert not w.collides(1.0, 0.3, 0.25)
    assert World(np.empty((0, 4))).clearance(0.0, 0.0) == math.inf


def test_grid_proximity_matches_brute_force() -> None:
    rng = np.random.default_rng(7)
    p = rng.uniform(-5, 5, (400, 2))
    seg = np.c_[p, p + rng.uniform(-0.5, 0.5, (400, 2))]
    w = World(seg)
    assert w._grid is not None
    for x, y in rng.uniform(-6, 6, (200, 2)):
        brute = float(np.min(w.nearest(x, y)[0]))
        assert w.clearance(x, y) == pytest.approx(brute)
        for r in (0.05, 0.3, 1.0):
            assert w.collides(x, y, r) == (brute <= r)
