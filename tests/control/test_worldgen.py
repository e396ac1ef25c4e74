from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sim_firmware.lab.worldgen import (
    FAMILIES,
    FamilyConfig,
    GenWorld,
    generate_suite,
    generate_world,
    reachable,
    segments_from_grid,
    union_boundary,
)

NEW = tuple(f for f in FAMILIES if f != "classic")


def test_deterministic_and_reachable() -> None:
    a, b = generate_world(7), generate_world(7)
    assert np.array_equal(a.segments, b.segments) and a.goal == b.goal and a.start == b.start
    assert a.goal is not None
    # start and goal are free for the 0.25 m disc; walls enclose the world
    assert not a.collides(a.start[0], a.start[1], 0.25)
    assert not a.collides(a.goal[0], a.goal[1], 0.25)
    assert a.n_segments >= 4


def test_classic_is_the_world_of_the_earlier_figures() -> None:
    """The classic family still gives the worlds the earlier suites used (fingerprint of
    seed 7 taken from the generator before the families existed): axis-aligned, on-axis."""
    w = generate_world(7)
    assert w.family == "classic" and w.rotation == 0.0
    assert w.n_segments == 16 and w.start == (0.0, 0.0, 3 * math.pi / 2)
    assert w.goal == pytest.approx((0.13738659158921301, -11.82))
    assert float(w.segments.sum()) == pytest.approx(-222.4)
    d = w.segments[:, 2:] - w.segments[:, :2]
    assert np.all((d[:, 0] == 0) | (d[:, 1] == 0))


def test_suite_of_50_distinct_worlds() -> None:
    ws = generate_suite(50, seed=2004)
    assert len(ws) == 50
    assert len({w.segments.tobytes() for w in ws}) == 50


def test_grid_segments_and_bfs() -> None:
    free = np.zeros((400, 400), dtype=bool)
    free[195:205, 190:230] = True  # 1.0 m x 4.0 m room around the origin
    seg = segments_from_grid(free)
    assert len(seg) == 4  # maximal merged edges of one rectangle
    assert reachable(free, (-0.5, 0.0), (2.5, 0.0), 0.25)
    free[195:205, 210:212] = False  # a wall across the room
    assert not reachable(free, (-0.5, 0.0), (2.5, 0.0), 0.25)


def test_union_boundary_of_overlapping_rectangles() -> None:
    """An L of two overlapping rectangles: the boundary is the L's outline (the edges inside
    the other rectangle are gone), perimeter 2 * (3 + 3) m; a seam between two touching
    rectangles is no wall."""
    a = [(0.0, 0.0), (3.0, 0.0), (3.0, 1.0), (0.0, 1.0)]
    b = [(2.0, 0.0), (3.0, 0.0), (3.0, 3.0), (2.0, 3.0)]
    seg = np.array(union_boundary([a, b]))
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    assert length.sum() == pytest.approx(12.0)  # shared pieces of x = 3, y = 0 drawn once
    mid = 0.5 * (seg[:, :2] + seg[:, 2:])
    assert not any(0.01 < x < 2.99 and 0.01 < y < 0.99 for x, y in mid)  # nothing inside
    c = [(3.0, 0.0), (5.0, 0.0), (5.0, 1.0), (3.0, 1.0)]  # touches a along x = 3
    seg = np.array(union_boundary([a, c]))
    assert not np.any((seg[:, 0] == 3.0) & (seg[:, 2] == 3.0))
    assert np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]).sum() == pytest.approx(12.0)


def _wall_angles(w: GenWorld) -> tuple[np.ndarray, np.ndarray]:
    d = w.segments[:, 2:] - w.segments[:, :2]
    return np.arctan2(d[:, 1], d[:, 0]), np.hypot(d[:, 0], d[:, 1])


def _mod90(a: np.ndarray | float) -> np.ndarray:
    """Angle folded into [-45, 45) deg."""
    return np.degrees(np.remainder(np.asarray(a) + math.pi / 4, math.pi / 2) - math.pi / 4)


@pytest.mark.parametrize("family", NEW)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_same_seed_same_world_and_solvable(family: str, seed: int) -> None:
    a = generate_world(seed, family=family)
    b = generate_world(seed, family=family)
    assert np.array_equal(a.segments, b.segments) and a.start == b.start and a.goal == b.goal
    assert a.family == family and a.goal is not None
    other = generate_world(seed, family="office" if family != "office" else "trap")
    assert a.segments.shape != other.segments.shape or not np.array_equal(
        a.segments, other.segments
    )
    # the stored shortest path is a real way for the 0.25 m disc (checked on the segments,
    # not on the generator's raster) and no shorter than the straight line
    pts = np.array(a.path)
    assert np.allclose(pts[0], a.start[:2]) and np.allclose(pts[-1], a.goal)
    straight = math.hypot(a.goal[0] - a.start[0], a.goal[1] - a.start[1])
    assert a.shortest_path >= straight - 1e-9
    for p, q in itertools.pairwise(pts):
        n = max(2, math.ceil(float(np.hypot(*(q - p))) / 0.05))
        for k in range(n + 1):
            x, y = p + (q - p) * k / n
            assert a.clearance(float(x), float(y)) > 0.25


def test_rotated_building_has_rotated_walls() -> None:
    cfg = FamilyConfig(rotate=False)
    for seed in (3, 4):
        flat = generate_world(seed, cfg, family="office")
        rot = generate_world(seed, family="office")
        assert flat.rotation == 0.0 and abs(_mod90(rot.rotation)) > 1.0
        c, s = math.cos(rot.rotation), math.sin(rot.rotation)
        f = flat.segments
        turned = np.column_stack(
            [c * f[:, 0] - s * f[:, 1], s * f[:, 0] + c * f[:, 1],
             c * f[:, 2] - s * f[:, 3], s * f[:, 2] + c * f[:, 3]]
        )  # fmt: skip
        assert np.allclose(turned, rot.segments)
        # most wall length lies along the building's axes, none along the world's
        ang, ln = _wall_angles(rot)
        along = np.abs(_mod90(ang - rot.rotation)) < 0.01
        assert ln[along].sum() > 0.8 * ln.sum()
        assert not np.any(np.abs(_mod90(ang[along])) < 0.01)


def test_rotated_is_the_classic_world_turned() -> None:
    base, rot = generate_world(11), generate_world(11, family="rotated")
    assert rot.goal is not None and base.goal is not None
    c, s = math.cos(rot.rotation), math.sin(rot.rotation)
    b = base.segments
    turned = np.column_stack(
        [c * b[:, 0] - s * b[:, 1], s * b[:, 0] + c * b[:, 1],
         c * b[:, 2] - s * b[:, 3], s * b[:, 2] + c * b[:, 3]]
    )  # fmt: skip
    assert np.allclose(turned, rot.segments) and abs(_mod90(rot.rotation)) > 1.0
    assert rot.shortest_path == base.shortest_path
    assert math.dist(rot.goal, rot.start[:2]) == pytest.approx(math.dist(base.goal, (0, 0)))


def test_start_heading_is_not_on_an_axis() -> None:
    """Start headings are uniform: neither on the world axes nor on the building's."""
    ws = [generate_world(s, family=f) for f in NEW for s in range(5)]
    off_world = [abs(float(_mod90(w.start[2]))) > 3.0 for w in ws]
    off_building = [abs(float(_mod90(w.start[2] - w.rotation))) > 3.0 for w in ws]
    assert sum(off_world) >= 15 and sum(off_building) >= 15
    spread = np.degrees(np.array([math.remainder(w.start[2] - w.rotation, math.tau) for w in ws]))
    assert spread.min() < -60 and spread.max() > 60


def test_diagonal_family_has_walls_at_30_to_60_degrees() -> None:
    found = 0
    for seed in range(4):
        w = generate_world(seed, family="diagonal")
        ang, ln = _wall_angles(w)
        rel = np.abs(np.degrees(np.remainder(ang - w.rotation, math.pi / 2)))
        found += bool(ln[(rel > 28) & (rel < 62)].sum() > 2.0)
    assert found >= 3


def _crosses_wall(w: GenWorld, a: tuple[float, float], b: tuple[float, float]) -> bool:
    ang = math.atan2(b[1] - a[1], b[0] - a[0])
    d = float(w.raycast(np.array([a]), np.array([ang]), 50.0)[0])
    return d < math.hypot(b[0] - a[0], b[1] - a[1])


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_trap_goal_is_in_a_room_behind_the_dead_end(seed: int) -> None:
    w = generate_world(seed, family="trap")
    assert w.dead_end is not None and w.goal is not None
    sx, sy = w.start[:2]
    gx, gy = w.goal
    dx, dy = w.dead_end
    # the dead-end corridor points at the goal, which is just behind its closed end
    bearing = math.remainder(math.atan2(gy - sy, gx - sx) - math.atan2(dy - sy, dx - sx), math.tau)
    assert abs(math.degrees(bearing)) < 15.0
    assert math.hypot(gx - dx, gy - dy) < 1.6
    assert math.hypot(dx - sx, dy - sy) < math.hypot(gx - sx, gy - sy)
    # ... behind a wall: the closed end, seen from just in front of it, hides the goal
    back = (dx - 0.1 * (dx - sx) / math.hypot(dx - sx, dy - sy),
            dy - 0.1 * (dy - sy) / math.hypot(dx - sx, dy - sy))  # fmt: skip
    assert _crosses_wall(w, back, (gx, gy))
    # and the way in is a detour
    assert w.shortest_path > math.hypot(gx - sx, gy - sy) + 2.5


def _components(seg: np.ndarray) -> list[np.ndarray]:
    """Segments grouped into connected chains by shared end points."""
    parent = list(range(len(seg)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    ends: dict[tuple[float, float], int] = {}
    for i, (x1, y1, x2, y2) in enumerate(seg):
        for p in ((round(x1, 6), round(y1, 6)), (round(x2, 6), round(y2, 6))):
            if p in ends:
                parent[find(i)] = find(ends[p])
            else:
                ends[p] = i
    groups: dict[int, list[int]] = {}
    for i in range(len(seg)):
        groups.setdefault(find(i), []).append(i)
    return [seg[g] for g in groups.values()]


def _sample(seg: np.ndarray, step: float = 0.01) -> np.ndarray:
    pts = []
    for x1, y1, x2, y2 in seg:
        n = max(2, math.ceil(math.hypot(x2 - x1, y2 - y1) / step))
        t = np.linspace(0.0, 1.0, n + 1)[:, None]
        pts.append(np.array([x1, y1]) + t * np.array([x2 - x1, y2 - y1]))
    return np.vstack(pts)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_clutter_obstacles_sizes_and_passages(seed: int) -> None:
    """A hall (one closed chain) and obstacles 0.3-0.8 m across, every gap >= 0.7 m
    (measured on the segments, independent of the generator's bookkeeping)."""
    w = generate_world(seed, family="clutter")
    comps = sorted(_components(w.segments), key=lambda c: float(np.ptp(c[:, 0::2])))
    assert len(comps) == w.obstacles + 1 and w.obstacles >= 5
    pts = [_sample(c) for c in comps]
    for c in pts[:-1]:  # obstacles; the largest chain is the hall
        diameter = float(np.hypot(*(c[:, None, :] - c[None, :, :]).transpose(2, 0, 1)).max())
        assert 0.2 < diameter <= 0.8 * math.sqrt(2) + 1e-6  # a disc, polygon or box side
    gap = math.inf
    for i in range(len(pts)):
        for j in range(i + 1, len(pts)):
            d = np.hypot(*(pts[i][:, None, :] - pts[j][None, :, :]).transpose(2, 0, 1))
            gap = min(gap, float(d.min()))
    assert gap >= 0.7 - 0.01
    assert w.min_gap >= 0.7 and abs(w.min_gap - gap) < 0.02
