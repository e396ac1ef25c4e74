"""Seeded procedural worlds in families (``generate_world(seed, family=...)``).

``classic`` (the suites of the earlier figures, unchanged: same seed, same world): free space
is painted on a 0.1 m occupancy grid as a union of rectangles (corridor legs, dead-end
branches, rooms, door gaps); boxes are painted back as occupied cells. Walls are the
free/occupied cell boundaries merged into maximal segments. The start and the goal are
verified connected by a grid BFS for a disc of ``robot_radius`` + ``margin``. Every classic
world is axis-aligned and starts exactly on a wall axis.

``rotated`` is the classic world of the same seed turned as a whole by a uniform random angle
about the start, with a uniform start heading (the direct comparison with classic).

The other families are built so that a navigator cannot lean on those regularities. Free space
is a union of convex polygons in a building frame (corridor legs at any angle with mitred
joints, dead-end branches, rooms, door openings through 0.2 m walls); walls are the exact
boundary of that union, plus closed obstacle polygons (discs as n-gons, boxes and convex
polygons at random orientation, chamfers across corridor corners). The whole building is
then rotated by a random angle and the start heading is drawn uniformly (``heading_spread``).

- ``office``: corridor legs with 90 deg turns (some corners chamfered), dead-end branches, a
  room with a door at the end, obstacles in the corridors.
- ``diagonal``: as office, but legs turn by 30-60 deg as well as 90 deg.
- ``trap``: a dead-end corridor pointing at the goal, which lies in a room right behind the
  closed end; the way in is a detour through a side corridor and a door.
- ``clutter``: a hall with an obstacle field at Pioneer scale (0.3-0.8 m obstacles, every gap
  between obstacles and walls >= 0.7 m).

Solvability and the shortest path are computed on a rasterised copy in the world frame
(``cell`` m): a cell is free if its centre is inside the free space and farther than
``robot_radius`` + ``margin`` from every wall; an 8-connected A* joins start and goal, and
the path is pulled taut along lines of sight (``GenWorld.shortest_path``, m).
"""

from __future__ import annotations

import heapq
import itertools
import math
import random
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sim_firmware.world import World

Rect = tuple[float, float, float, float]
Grid = NDArray[np.bool_]

CELL = 0.1  # m
SIZE = 400  # cells per side (40 m)
ORIGIN = -20.0  # m, world coordinate of cell edge 0


@dataclass(frozen=True, slots=True)
class GenConfig:
    legs: tuple[int, int] = (1, 3)
    leg_length: tuple[float, float] = (3.0, 8.0)
    width: tuple[float, float] = (1.2, 2.0)
    branch_prob: float = 0.5
    branch_length: tuple[float, float] = (1.5, 3.5)
    room_prob: float = 0.5
    room_size: tuple[float, float] = (3.0, 5.0)
    door_width: tuple[float, float] = (0.9, 1.3)
    boxes: tuple[int, int] = (0, 2)
    box_size: tuple[float, float] = (0.3, 0.7)
    robot_radius: float = 0.25
    margin: float = 0.1  # passages >= 0.7 m (the office gap beside the box: 0.75 m)


def _c(v: float) -> int:
    return round((v - ORIGIN) / CELL)


def _paint(grid: Grid, x0: float, y0: float, x1: float, y1: float, v: bool) -> None:
    a, b = sorted((_c(x0), _c(x1)))
    c, d = sorted((_c(y0), _c(y1)))
    grid[max(c, 0) : min(d, SIZE), max(a, 0) : min(b, SIZE)] = v


def _free_rect(grid: Grid, x0: float, y0: float, x1: float, y1: float) -> bool:
    a, b = sorted((_c(x0), _c(x1)))
    c, d = sorted((_c(y0), _c(y1)))
    if a < 2 or c < 2 or b > SIZE - 2 or d > SIZE - 2:
        return False
    return not grid[c:d, a:b].any()


def segments_from_grid(free: Grid) -> NDArray[np.float64]:
    """Free/occupied boundaries as maximal axis-aligned segments (N, 4), metres."""
    f = np.pad(free, 1)
    segs: list[tuple[float, float, float, float]] = []
    h = f[1:, :] != f[:-1, :]  # horizontal edges: between rows r-1 and r (padded index)
    for r in range(h.shape[0]):
        row = h[r]
        if not row.any():
            continue
        cols = np.flatnonzero(np.diff(np.r_[0, row.astype(np.int8), 0]))
        y = ORIGIN + r * CELL
        for s, e in zip(cols[::2], cols[1::2], strict=True):
            segs.append((ORIGIN + (s - 1) * CELL, y, ORIGIN + (e - 1) * CELL, y))
    v = f[:, 1:] != f[:, :-1]
    for c in range(v.shape[1]):
        col = v[:, c]
        if not col.any():
            continue
        rows = np.flatnonzero(np.diff(np.r_[0, col.astype(np.int8), 0]))
        x = ORIGIN + c * CELL
        for s, e in zip(rows[::2], rows[1::2], strict=True):
            segs.append((x, ORIGIN + (s - 1) * CELL, x, ORIGIN + (e - 1) * CELL))
    return np.array(segs, dtype=np.float64).reshape(-1, 4)


def _erode(free: Grid, r_cells: int) -> Grid:
    """Cells whose disc of r_cells is entirely free."""
    ok = free.copy()
    n = free.shape[0]
    for dy in range(-r_cells, r_cells + 1):
        for dx in range(-r_cells, r_cells + 1):
            if dx * dx + dy * dy > r_cells * r_cells:
                continue
            sh = np.zeros_like(free)
            ys = slice(max(dy, 0), n + min(dy, 0))
            yd = slice(max(-dy, 0), n + min(-dy, 0))
            xs = slice(max(dx, 0), n + min(dx, 0))
            xd = slice(max(-dx, 0), n + min(-dx, 0))
            sh[yd, xd] = free[ys, xs]
            ok &= sh
    return ok


def reachable(
    free: np.ndarray, start: tuple[float, float], goal: tuple[float, float], radius: float
) -> bool:
    """Grid BFS (4-connected) for a disc of ``radius`` from start to goal."""
    ok = _erode(free, math.ceil(radius / CELL))
    s = (_c(start[1]), _c(start[0]))
    g = (_c(goal[1]), _c(goal[0]))
    if not (ok[s] and ok[g]):
        return False
    seen = np.zeros_like(ok)
    seen[s] = True
    q = deque([s])
    while q:
        r, c = q.popleft()
        if (r, c) == g:
            return True
        for nr, nc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            if ok[nr, nc] and not seen[nr, nc]:
                seen[nr, nc] = True
                q.append((nr, nc))
    return False


_DIRS = ((1, 0), (0, 1), (-1, 0), (0, -1))


def _leg_rect(
    x: float, y: float, d: int, length: float, w: float
) -> tuple[Rect, tuple[float, float]]:
    dx, dy = _DIRS[d]
    h = w / 2
    x1, y1 = x + dx * length, y + dy * length
    # the rectangle covers the centreline segment widened by w/2 on every side
    return (min(x, x1) - h, min(y, y1) - h, max(x, x1) + h, max(y, y1) + h), (x1, y1)


def _try_generate(rng: random.Random, cfg: GenConfig, name: str) -> tuple[World, Grid] | None:
    free = np.zeros((SIZE, SIZE), dtype=bool)
    w = round(rng.uniform(*cfg.width), 1)
    x, y, d = 0.0, 0.0, rng.randrange(4)
    start = (x, y, d * math.pi / 2)
    start_xy = (x, y)
    legs = rng.randint(*cfg.legs)
    centre: list[tuple[float, float, int, float]] = []  # leg start, dir, length
    for i in range(legs):
        length = round(rng.uniform(*cfg.leg_length), 1)
        rect, end = _leg_rect(x, y, d, length, w)
        if i > 0:  # must not overlap earlier legs except at the joint square
            dx, dy = _DIRS[d]
            probe, _ = _leg_rect(x + dx * w, y + dy * w, d, max(length - w, 0.1), w)
            if not _free_rect(free, *probe):
                return None
        elif not _free_rect(free, *rect):
            return None
        # back wall 1 m behind the start (first leg only)
        if i == 0:
            dx, dy = _DIRS[d]
            rect0, _ = _leg_rect(x - dx * 1.0, y - dy * 1.0, d, length + 1.0, w)
            _paint(free, *rect0, True)
        else:
            _paint(free, *rect, True)
        centre.append((x, y, d, length))
        x, y = end
        d = (d + rng.choice((1, 3))) % 4
    goal = (x, y)
    last_d = centre[-1][2]
    # dead-end branches (junctions)
    for lx, ly, ld, ll in centre:
        if rng.random() < cfg.branch_prob and ll > 2.5:
            t = rng.uniform(1.2, ll - 1.2)
            bx, by = lx + _DIRS[ld][0] * t, ly + _DIRS[ld][1] * t
            bd = (ld + rng.choice((1, 3))) % 4
            bl = rng.uniform(*cfg.branch_length)
            dx, dy = _DIRS[bd]
            probe, _ = _leg_rect(bx + dx * w, by + dy * w, bd, bl, w)
            if _free_rect(free, *probe):
                rect, _ = _leg_rect(bx, by, bd, bl + w / 2, w)
                _paint(free, *rect, True)
    # a room off the end of the last leg, behind a wall with a door
    if rng.random() < cfg.room_prob:
        rw = round(rng.uniform(*cfg.room_size), 1)
        rh = round(rng.uniform(*cfg.room_size), 1)
        dx, dy = _DIRS[last_d]
        wall = 0.2
        cx, cy = x + dx * (w / 2 + wall + rh / 2), y + dy * (w / 2 + wall + rh / 2)
        hx, hy = (rh / 2, rw / 2) if dx else (rw / 2, rh / 2)
        room = (cx - hx, cy - hy, cx + hx, cy + hy)
        if _free_rect(free, *room):
            _paint(free, *room, True)
            dw = rng.uniform(*cfg.door_width) / 2
            if dx:
                _paint(free, x + dx * w / 2, y - dw, x + dx * (w / 2 + wall), y + dw, True)
            else:
                _paint(free, x - dw, y + dy * w / 2, x + dw, y + dy * (w / 2 + wall), True)
            off = rng.uniform(-0.3, 0.3) * min(rw, rh)
            goal = (
                cx + (0.0 if dx else off) + dx * 0.2 * rh,
                cy + (off if dx else 0.0) + dy * 0.2 * rh,
            )
    # boxes along the legs, away from start and goal
    for _ in range(rng.randint(*cfg.boxes)):
        lx, ly, ld, ll = rng.choice(centre)
        if ll < 3.0:
            continue
        t = rng.uniform(1.5, ll - 1.0)
        bx, by = lx + _DIRS[ld][0] * t, ly + _DIRS[ld][1] * t
        side = rng.uniform(-w / 2, w / 2)
        px, py = (bx, by + side) if _DIRS[ld][0] else (bx + side, by)
        s1, s2 = rng.uniform(*cfg.box_size), rng.uniform(*cfg.box_size)
        if (
            math.hypot(px - start[0], py - start[1]) < 1.5
            or math.hypot(px - goal[0], py - goal[1]) < 1.5
        ):
            continue
        trial = free.copy()
        _paint(trial, px - s1 / 2, py - s2 / 2, px + s1 / 2, py + s2 / 2, False)
        if reachable(trial, start_xy, goal, cfg.robot_radius + cfg.margin):
            free = trial
    if not reachable(free, start_xy, goal, cfg.robot_radius + cfg.margin):
        return None
    world = World(segments=segments_from_grid(free), start=start, goal=goal, name=name)
    return world, free


def _classic(seed: int, cfg: GenConfig, name: str) -> tuple[World, Grid]:
    rng = random.Random(seed)
    for _ in range(200):
        got = _try_generate(rng, cfg, name)
        if got is not None:
            return got
    raise RuntimeError(f"no valid world for seed {seed}")


# ---------------------------------------------------------------------------- families
FAMILIES = ("classic", "rotated", "office", "diagonal", "trap", "clutter")
Vec = tuple[float, float]
Poly = list[Vec]  # convex, counter-clockwise (obstacles: any simple polygon)
Segment = tuple[float, float, float, float]


@dataclass(eq=False)
class GenWorld(World):
    """A generated world with what the generator knows about it."""

    family: str = "classic"
    seed: int = 0
    shortest_path: float = math.nan  # m, robot-disc free space (see module docstring)
    path: tuple[Vec, ...] = ()  # its waypoints, start to goal
    rotation: float = 0.0  # rad, whole building (0 for classic)
    dead_end: Vec | None = None  # trap: centre of the closed end the corridor points at
    obstacles: int = 0  # closed obstacle polygons (chamfers included)
    min_gap: float = math.nan  # m, clutter: smallest gap between obstacles / walls


@dataclass(frozen=True, slots=True)
class FamilyConfig:
    legs: tuple[int, int] = (2, 4)
    leg_length: tuple[float, float] = (3.0, 7.0)
    width: tuple[float, float] = (1.2, 2.0)
    branch_prob: float = 0.5
    branch_length: tuple[float, float] = (1.5, 3.5)
    room_prob: float = 0.7
    room_size: tuple[float, float] = (3.0, 5.0)
    door_width: tuple[float, float] = (0.9, 1.3)
    wall: float = 0.2  # m, wall thickness between a corridor and a room
    obstacles: tuple[int, int] = (0, 3)  # per corridor world
    obstacle_size: tuple[float, float] = (0.3, 0.8)  # m, extent (disc diameter, box side)
    chamfer_prob: float = 0.4  # per 90 deg corner
    diagonal_turn: tuple[float, float] = (30.0, 60.0)  # deg
    diagonal_prob: float = 0.6  # share of diagonal turns in the diagonal family
    hall: tuple[float, float] = (8.0, 14.0)  # m, clutter hall side lengths
    passage: float = 0.7  # m, clutter: smallest gap between obstacles and walls
    heading_spread: float = math.pi  # start heading uniform within +- this of the first leg
    rotate: bool = True  # rotate the whole building by a uniform random angle
    robot_radius: float = 0.25
    margin: float = 0.05  # m, the solvability disc is robot_radius + margin
    cell: float = 0.05  # m, raster of the solvability check and the shortest path


def _rot(p: Vec, c: float, s: float) -> Vec:
    return (c * p[0] - s * p[1], s * p[0] + c * p[1])


def _rotate_segments(seg: NDArray[np.float64], c: float, s: float) -> NDArray[np.float64]:
    """Segments (N, 4) turned about the origin by the angle of cosine c, sine s."""
    x1, y1, x2, y2 = seg[:, 0], seg[:, 1], seg[:, 2], seg[:, 3]
    return np.column_stack([c * x1 - s * y1, s * x1 + c * y1, c * x2 - s * y2, s * x2 + c * y2])


def _frame(x: float, y: float, a: float, pts: Sequence[Vec]) -> Poly:
    """Points given in a frame at (x, y) with heading a, in the parent frame."""
    c, s = math.cos(a), math.sin(a)
    return [(x + c * u - s * v, y + s * u + c * v) for u, v in pts]


def _box(x: float, y: float, a: float, u0: float, u1: float, v0: float, v1: float) -> Poly:
    """Rectangle u0..u1 along heading a, v0..v1 across, from (x, y); counter-clockwise."""
    return _frame(x, y, a, [(u0, v0), (u1, v0), (u1, v1), (u0, v1)])


def _ngon(x: float, y: float, r: float, angles: Sequence[float]) -> Poly:
    return [(x + r * math.cos(t), y + r * math.sin(t)) for t in sorted(angles)]


def _area2(p: Poly) -> float:
    return sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(p, p[1:] + p[:1], strict=True))


def _ccw(p: Poly) -> Poly:
    return p if _area2(p) > 0 else p[::-1]


def _hull(pts: Sequence[Vec]) -> Poly:
    """Convex hull, counter-clockwise (monotone chain)."""
    ps = sorted(set(pts))

    def half(seq: Sequence[Vec]) -> list[Vec]:
        out: list[Vec] = []
        for p in seq:
            while len(out) >= 2:
                (ax, ay), (bx, by) = out[-2], out[-1]
                if (bx - ax) * (p[1] - ay) - (by - ay) * (p[0] - ax) > 1e-12:
                    break
                out.pop()
            out.append(p)
        return out

    lo, hi = half(ps), half(ps[::-1])
    return lo[:-1] + hi[:-1]


def _clip_inside(a: Vec, b: Vec, poly: Poly, first: bool) -> tuple[float, float] | None:
    """Parameter interval of the edge a->b (of a CCW polygon) strictly inside the convex CCW
    ``poly``. Lying on an edge of ``poly`` counts as inside if the two polygons are on
    opposite sides (a seam), or on the same side and ``poly`` comes first (drawn once)."""
    t0, t1 = 0.0, 1.0
    dx, dy = b[0] - a[0], b[1] - a[1]
    n = len(poly)
    for i in range(n):
        vx, vy = poly[i]
        wx, wy = poly[(i + 1) % n]
        nx, ny = wy - vy, vx - wx  # outward normal of a CCW edge
        num = nx * (a[0] - vx) + ny * (a[1] - vy)  # > 0: a is outside this edge
        den = nx * dx + ny * dy
        if abs(den) < 1e-12 * math.hypot(nx, ny) * math.hypot(dx, dy):
            if abs(num) <= 1e-9 * math.hypot(nx, ny):  # on this edge's line
                same_side = nx * dy - ny * dx > 0.0
                if not same_side or first:
                    continue
                return None
            if num > 0.0:
                return None  # parallel and outside
            continue
        t = -num / den
        if den < 0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
        if t0 >= t1 - 1e-12:
            return None
    return t0, t1


def _inside(p: Vec, poly: Poly) -> bool:
    n = len(poly)
    for i in range(n):
        vx, vy = poly[i]
        wx, wy = poly[(i + 1) % n]
        if (wy - vy) * (p[0] - vx) + (vx - wx) * (p[1] - vy) >= -1e-12:
            return False
    return True


def _bbox(p: Poly) -> tuple[float, float, float, float]:
    xs, ys = [q[0] for q in p], [q[1] for q in p]
    return min(xs), min(ys), max(xs), max(ys)


def _bbox_overlap(a: Poly, b: Poly, pad: float = 0.0) -> bool:
    ax0, ay0, ax1, ay1 = _bbox(a)
    bx0, by0, bx1, by1 = _bbox(b)
    return ax0 - pad <= bx1 and bx0 - pad <= ax1 and ay0 - pad <= by1 and by0 - pad <= ay1


def union_boundary(polys: Sequence[Poly]) -> list[Segment]:
    """The boundary of a union of convex CCW polygons as segments: each edge minus the parts
    inside another polygon, minus seams (another polygon right outside it); an edge shared
    by two polygons on the same side is drawn once."""
    out: list[Segment] = []
    for i, p in enumerate(polys):
        others = [(j, q) for j, q in enumerate(polys) if j != i and _bbox_overlap(p, q, 1e-6)]
        n = len(p)
        for k in range(n):
            a, b = p[k], p[(k + 1) % n]
            keep = [(0.0, 1.0)]
            for j, q in others:
                iv = _clip_inside(a, b, q, j < i)
                if iv is None:
                    continue
                nxt: list[tuple[float, float]] = []
                for s0, s1 in keep:
                    if iv[1] <= s0 or iv[0] >= s1:
                        nxt.append((s0, s1))
                        continue
                    if iv[0] > s0:
                        nxt.append((s0, iv[0]))
                    if iv[1] < s1:
                        nxt.append((iv[1], s1))
                keep = nxt
                if not keep:
                    break
            dx, dy = b[0] - a[0], b[1] - a[1]
            ln = math.hypot(dx, dy)
            nx, ny = dy / ln, -dx / ln
            for s0, s1 in keep:
                if (s1 - s0) * ln < 1e-3:
                    continue
                tm = 0.5 * (s0 + s1)
                probe = (a[0] + tm * dx + 0.01 * nx, a[1] + tm * dy + 0.01 * ny)
                if any(_inside(probe, q) for _, q in others):
                    continue  # a seam between two pieces of free space
                out.append((a[0] + s0 * dx, a[1] + s0 * dy, a[0] + s1 * dx, a[1] + s1 * dy))
    return out


def _overlap(a: Poly, b: Poly) -> bool:
    """Convex polygons a and b share interior (separating axis test)."""
    if not _bbox_overlap(a, b):
        return False
    for p, q in ((a, b), (b, a)):
        n = len(p)
        for i in range(n):
            vx, vy = p[i]
            wx, wy = p[(i + 1) % n]
            nx, ny = wy - vy, vx - wx
            lo = min(nx * (x - vx) + ny * (y - vy) for x, y in q)
            if lo >= -1e-9:
                return False
    return True


# ---------------------------------------------------------------------------- raster
@dataclass(slots=True)
class Raster:
    """A cell raster over a box of the world frame; ``ok`` marks free cells for the disc."""

    x0: float
    y0: float
    cell: float
    ok: Grid

    def index(self, x: float, y: float) -> tuple[int, int]:
        return (math.floor((y - self.y0) / self.cell), math.floor((x - self.x0) / self.cell))

    def free_at(self, x: float, y: float) -> bool:
        r, c = self.index(x, y)
        return 0 <= r < self.ok.shape[0] and 0 <= c < self.ok.shape[1] and bool(self.ok[r, c])


def disc_raster(
    segments: NDArray[np.float64],
    inside: Callable[[NDArray[np.float64], NDArray[np.float64]], Grid],
    radius: float,
    cell: float,
) -> Raster:
    """Cells whose centre satisfies ``inside`` (vectorised over x, y arrays) and lies farther
    than ``radius`` from every segment."""
    x0, y0 = float(segments[:, 0::2].min()) - 0.5, float(segments[:, 1::2].min()) - 0.5
    x1, y1 = float(segments[:, 0::2].max()) + 0.5, float(segments[:, 1::2].max()) + 0.5
    nx, ny = math.ceil((x1 - x0) / cell), math.ceil((y1 - y0) / cell)
    xs = x0 + (np.arange(nx) + 0.5) * cell
    ys = y0 + (np.arange(ny) + 0.5) * cell
    gx, gy = np.meshgrid(xs, ys)
    ok = inside(gx, gy)
    pad = radius + cell
    for ax, ay, bx, by in segments:
        c0 = max(math.floor((min(ax, bx) - pad - x0) / cell), 0)
        c1 = min(math.ceil((max(ax, bx) + pad - x0) / cell), nx)
        r0 = max(math.floor((min(ay, by) - pad - y0) / cell), 0)
        r1 = min(math.ceil((max(ay, by) + pad - y0) / cell), ny)
        if c0 >= c1 or r0 >= r1:
            continue
        px, py = gx[r0:r1, c0:c1] - ax, gy[r0:r1, c0:c1] - ay
        ex, ey = bx - ax, by - ay
        t = np.clip((px * ex + py * ey) / (ex * ex + ey * ey), 0.0, 1.0)
        d2 = (px - t * ex) ** 2 + (py - t * ey) ** 2
        ok[r0:r1, c0:c1] &= d2 > radius * radius
    return Raster(x0, y0, cell, ok)


_NB = tuple((dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc)


def shortest_path(raster: Raster, start: Vec, goal: Vec) -> list[Vec] | None:
    """8-connected A* over ``raster.ok`` from start to goal, pulled taut along lines of sight;
    None if the goal cannot be reached."""
    ok = raster.ok
    s, g = raster.index(*start), raster.index(*goal)
    if not (raster.free_at(*start) and raster.free_at(*goal)):
        return None
    h_rows, w_cols = ok.shape
    best = {s: 0.0}
    came: dict[tuple[int, int], tuple[int, int]] = {}
    heap = [(math.hypot(s[0] - g[0], s[1] - g[1]), 0.0, s)]
    while heap:
        _, d, cur = heapq.heappop(heap)
        if cur == g:
            break
        if d > best[cur]:
            continue
        r, c = cur
        for dr, dc in _NB:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < h_rows and 0 <= nc < w_cols and ok[nr, nc]):
                continue
            if dr and dc and not (ok[r, nc] and ok[nr, c]):
                continue  # no corner cutting
            nd = d + (1.4142135623730951 if dr and dc else 1.0)
            if nd < best.get((nr, nc), math.inf):
                best[(nr, nc)] = nd
                came[(nr, nc)] = cur
                heapq.heappush(heap, (nd + math.hypot(nr - g[0], nc - g[1]), nd, (nr, nc)))
    if g not in best:
        return None
    cells = [g]
    while cells[-1] != s:
        cells.append(came[cells[-1]])
    cells.reverse()
    cs = raster.cell
    pts = [start] + [
        (raster.x0 + (c + 0.5) * cs, raster.y0 + (r + 0.5) * cs) for r, c in cells[1:-1]
    ]
    pts.append(goal)

    def sight(a: Vec, b: Vec) -> bool:
        n = max(2, math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / (0.5 * cs)))
        t = np.linspace(0.0, 1.0, n + 1)
        c = np.floor((a[0] + (b[0] - a[0]) * t - raster.x0) / cs).astype(np.int64)
        r = np.floor((a[1] + (b[1] - a[1]) * t - raster.y0) / cs).astype(np.int64)
        if c.min() < 0 or r.min() < 0 or c.max() >= w_cols or r.max() >= h_rows:
            return False
        return bool(ok[r, c].all())

    taut = [pts[0]]
    i = 0
    while i < len(pts) - 1:
        j = i + 1
        while j + 1 < len(pts) and sight(pts[i], pts[j + 1]):
            j += 1
        taut.append(pts[j])
        i = j
    return taut


def path_length(pts: Sequence[Vec]) -> float:
    return sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(pts))


def _polys_inside(
    free: Sequence[Poly], obstacles: Sequence[Poly]
) -> Callable[[NDArray[np.float64], NDArray[np.float64]], Grid]:
    def inside(x: NDArray[np.float64], y: NDArray[np.float64]) -> Grid:
        m = np.zeros(x.shape, dtype=bool)
        for p in free:
            q = np.ones(x.shape, dtype=bool)
            for (vx, vy), (wx, wy) in zip(p, p[1:] + p[:1], strict=True):
                q &= (wy - vy) * (x - vx) + (vx - wx) * (y - vy) < 0.0
            m |= q
        for p in obstacles:  # even-odd rule (any simple polygon)
            q = np.zeros(x.shape, dtype=bool)
            for (vx, vy), (wx, wy) in zip(p, p[1:] + p[:1], strict=True):
                cross = (vy > y) != (wy > y)
                with np.errstate(divide="ignore", invalid="ignore"):
                    xi = vx + (y - vy) * (wx - vx) / (wy - vy)
                q ^= cross & (x < xi)
            m &= ~q
        return m

    return inside


# ---------------------------------------------------------------------------- layouts
@dataclass
class _Layout:
    """A building in its own frame: start at the origin, first leg along +x."""

    free: list[Poly]
    obstacles: list[Poly]
    start: Vec
    goal: Vec
    heading: float = 0.0  # direction of the first leg
    dead_end: Vec | None = None
    min_gap: float = math.nan


@dataclass
class _Leg:
    x: float
    y: float
    a: float
    length: float


def _joint(x: float, y: float, a1: float, a2: float, h: float) -> Poly:
    """Mitre between a leg ending at (x, y) with heading a1 and one leaving with a2."""
    d = math.remainder(a2 - a1, math.tau)
    out = a1 + 0.5 * d - math.copysign(0.5 * math.pi, d)  # bisector toward the outer side
    m = h / math.cos(0.5 * d)
    pts = [
        (x + h * math.cos(a + k * math.pi / 2), y + h * math.sin(a + k * math.pi / 2))
        for a in (a1, a2)
        for k in (1, -1)
    ]
    pts.append((x + m * math.cos(out), y + m * math.sin(out)))
    return _hull(pts)


def _obstacle(rng: random.Random, x: float, y: float, cfg: FamilyConfig) -> tuple[Poly, float]:
    """A disc (n-gon), a box or a convex polygon at random orientation; (polygon, radius)."""
    lo, hi = cfg.obstacle_size
    kind = rng.randrange(3)
    if kind == 0:  # disc
        r = 0.5 * rng.uniform(lo, hi)
        n = rng.randint(8, 12)
        ph = rng.uniform(0, math.tau)
        return _ngon(x, y, r, [ph + k * math.tau / n for k in range(n)]), r
    if kind == 1:  # box
        a, b = rng.uniform(lo, hi), rng.uniform(lo, hi)
        p = _ccw(_box(x, y, rng.uniform(0, math.pi), -a / 2, a / 2, -b / 2, b / 2))
        return p, 0.5 * math.hypot(a, b)
    r = 0.5 * rng.uniform(lo, hi)  # convex polygon inscribed in a circle
    n = rng.randint(5, 7)
    return _ngon(x, y, r, [rng.uniform(0, math.tau) for _ in range(n)]), r


def _corridor_side(
    rng: random.Random, poly: Poly, a: float, w: float, passage: float, both: bool = True
) -> float | None:
    """Lateral offset for an obstacle (``poly`` about the origin) in a corridor of width w
    along heading a: flush against a wall (2 cm into it, no slit behind it), or, when
    ``both`` and there is room, free-standing with >= ``passage`` on both sides; None if
    the gap left beside it would be narrower than ``passage`` + 5 cm."""
    nx, ny = -math.sin(a), math.cos(a)
    across = [u * nx + v * ny for u, v in poly]
    hi, lo = max(across), min(across)
    free = w - (hi - lo)
    if both and free >= 2 * passage + 0.1 and rng.random() < 0.5:
        room = 0.5 * free - passage
        return rng.uniform(-room, room) - 0.5 * (hi + lo)
    if free + 0.02 < passage + 0.05:
        return None
    if rng.random() < 0.5:
        return 0.5 * w - hi + 0.02
    return -0.5 * w - lo - 0.02


def _corridors(rng: random.Random, cfg: FamilyConfig, diagonal: bool) -> _Layout | None:
    w = round(rng.uniform(*cfg.width), 2)
    h = w / 2
    free: list[Poly] = []
    legs: list[_Leg] = []
    obstacles: list[Poly] = []
    x, y, a = 0.0, 0.0, 0.0
    n_legs = rng.randint(*cfg.legs)
    for i in range(n_legs):
        length = round(rng.uniform(*cfg.leg_length), 2)
        back = 1.0 if i == 0 else 0.0
        rect = _box(x, y, a, -back, length + (h if i == n_legs - 1 else 0.0), -h, h)
        probe = _box(x, y, a, w, length + h + cfg.wall, -h - cfg.wall, h + cfg.wall)
        if any(_overlap(probe, q) for q in free[: max(len(free) - 2, 0)]):
            return None
        if i > 0:
            prev = legs[-1]
            free.append(_joint(x, y, prev.a, a, h))
        free.append(rect)
        legs.append(_Leg(x, y, a, length))
        x, y = x + length * math.cos(a), y + length * math.sin(a)
        if diagonal and rng.random() < cfg.diagonal_prob:
            turn = math.radians(rng.uniform(*cfg.diagonal_turn))
        else:
            turn = math.pi / 2
        a = math.remainder(a + rng.choice((1, -1)) * turn, math.tau)
    # chamfers across 90 deg outer corners
    for prev, leg in itertools.pairwise(legs):
        d = math.remainder(leg.a - prev.a, math.tau)
        if abs(abs(d) - math.pi / 2) > 1e-9 or rng.random() >= cfg.chamfer_prob:
            continue
        out = prev.a - math.copysign(math.pi / 2, d)
        mx = leg.x + h * (math.cos(prev.a) + math.cos(out))
        my = leg.y + h * (math.sin(prev.a) + math.sin(out))
        c = rng.uniform(0.3, 0.5) * w
        tri = [
            (mx, my),
            (mx - c * math.cos(prev.a), my - c * math.sin(prev.a)),
            (mx - c * math.cos(out), my - c * math.sin(out)),
        ]
        obstacles.append(_ccw(tri))
    goal = (x, y)
    last = legs[-1]
    # a room off the end of the last leg, behind a wall with a door
    if rng.random() < cfg.room_prob:
        rw = round(rng.uniform(*cfg.room_size), 2)
        rh = round(rng.uniform(*cfg.room_size), 2)
        off = rng.uniform(-1, 1) * max(0.0, rw / 2 - h - 0.3)
        u0 = h + cfg.wall
        room = _box(x, y, last.a, u0, u0 + rh, off - rw / 2, off + rw / 2)
        probe = _box(
            x,
            y,
            last.a,
            h + 0.05,
            u0 + rh + cfg.wall,
            off - rw / 2 - cfg.wall,
            off + rw / 2 + cfg.wall,
        )
        if not any(_overlap(probe, q) for q in free):
            dw = min(rng.uniform(*cfg.door_width), w - 0.1) / 2
            free.append(room)
            free.append(_box(x, y, last.a, h - 0.05, u0 + 0.05, -dw, dw))
            gu = u0 + rh * rng.uniform(0.45, 0.75)
            gv = off + rng.uniform(-0.25, 0.25) * rw
            goal = _frame(x, y, last.a, [(gu, gv)])[0]
    # dead-end branches
    for leg in legs:
        if rng.random() >= cfg.branch_prob or leg.length < 2.5:
            continue
        t = rng.uniform(1.2, leg.length - 1.2)
        bx, by = leg.x + t * math.cos(leg.a), leg.y + t * math.sin(leg.a)
        ba = leg.a + rng.choice((1, -1)) * math.pi / 2
        bl = rng.uniform(*cfg.branch_length)
        probe = _box(bx, by, ba, h + cfg.wall, bl + h + cfg.wall, -h - cfg.wall, h + cfg.wall)
        if not any(_overlap(probe, q) for q in free):
            free.append(_box(bx, by, ba, 0.0, bl + h, -h, h))
    # obstacles in the corridors, away from start and goal, leaving a >= passage gap
    for _ in range(rng.randint(*cfg.obstacles)):
        leg = rng.choice(legs)
        if leg.length < 3.0:
            continue
        t = rng.uniform(1.5, leg.length - 1.0)
        px, py = leg.x + t * math.cos(leg.a), leg.y + t * math.sin(leg.a)
        poly, _ = _obstacle(rng, 0.0, 0.0, cfg)
        side = _corridor_side(rng, poly, leg.a, w, cfg.passage)
        if side is None:
            continue
        ox, oy = px - side * math.sin(leg.a), py + side * math.cos(leg.a)
        if math.hypot(ox, oy) < 1.5 or math.hypot(ox - goal[0], oy - goal[1]) < 1.5:
            continue
        obstacles.append([(ox + u, oy + v) for u, v in poly])
    return _Layout(free, obstacles, (0.0, 0.0), goal)


def _trap(rng: random.Random, cfg: FamilyConfig) -> _Layout | None:
    """Dead end pointing at the goal; the room behind it is entered by a detour."""
    w = round(rng.uniform(*cfg.width), 2)
    h, t = w / 2, cfg.wall
    length = round(rng.uniform(5.0, 9.0), 2)
    rw = round(rng.uniform(*cfg.room_size), 2)
    rh = round(rng.uniform(*cfg.room_size), 2)
    yc = rng.uniform(h - rw / 2 + 0.3, rw / 2 - h - 0.3)
    top = yc + rw / 2
    yd = top + t + h  # detour corridor centreline
    xr0 = length + h + t
    xb = rng.uniform(1.5, length - 2.5)  # the side branch leaves the main corridor here
    dw = min(rng.uniform(*cfg.door_width), w - 0.1)
    xd = rng.uniform(xr0 + 0.4 + dw / 2, xr0 + rh - 0.4 - dw / 2)
    xe = max(xd + rng.uniform(0.0, 2.0), xd + dw / 2 - h + 0.1)
    free = [
        _box(0, 0, 0, -1.0, length + h, -h, h),  # main corridor, closed at x = length + h
        _box(xb, 0, math.pi / 2, 0.0, yd, -h, h),  # side branch up to the detour
        _joint(xb, yd, math.pi / 2, 0.0, h),
        _box(xb, yd, 0.0, 0.0, xe - xb + h, -h, h),  # detour corridor over the room
        _box(xr0, yc, 0.0, 0.0, rh, -rw / 2, rw / 2),  # the room behind the dead end
        _box(xd, top, 0.0, -dw / 2, dw / 2, -0.05, t + 0.05),  # its door
    ]
    if rng.random() < cfg.branch_prob:  # a second dead end on the other side
        xo = rng.uniform(1.2, length - 1.2)
        free.append(_box(xo, 0, -math.pi / 2, 0.0, rng.uniform(*cfg.branch_length) + h, -h, h))
    gx = xr0 + rng.uniform(0.6, 1.2)
    gy = rng.uniform(max(yc - rw / 2 + 0.6, -h), min(top - 0.6, h))
    obstacles: list[Poly] = []
    for _ in range(rng.randint(0, 2)):
        px = rng.uniform(1.5, length - 0.5)
        poly, r = _obstacle(rng, 0.0, 0.0, cfg)
        py = _corridor_side(rng, poly, 0.0, w, cfg.passage, both=False)
        if py is None or abs(px - xb) < h + r + 0.2:
            continue  # too big, or in the branch mouth
        obstacles.append([(px + u, py + v) for u, v in poly])
    lay = _Layout(free, obstacles, (0.0, 0.0), (gx, gy), dead_end=(length + h, 0.0))
    if rng.random() < 0.5:  # the detour on the right instead
        lay.free = [_ccw([(p, -q) for p, q in f]) for f in lay.free]
        lay.obstacles = [_ccw([(p, -q) for p, q in f]) for f in lay.obstacles]
        lay.goal = (gx, -gy)
    return lay


def _clutter(rng: random.Random, cfg: FamilyConfig) -> _Layout | None:
    """A hall with an obstacle field: every gap >= cfg.passage (bounding circles)."""
    wx, wy = rng.uniform(*cfg.hall), rng.uniform(cfg.hall[0] * 0.75, cfg.hall[1] * 0.75)
    sy = rng.uniform(-wy / 2 + 1.0, wy / 2 - 1.0)
    x0, y0, x1, y1 = -0.8, -wy / 2 - sy, wx - 0.8, wy / 2 - sy  # start at the origin
    goal = (wx - 1.8, rng.uniform(y0 + 1.0, y1 - 1.0))
    placed: list[tuple[float, float, float]] = []
    obstacles: list[Poly] = []
    gap = cfg.passage
    for _ in range(int(wx * wy / rng.uniform(0.8, 2.0))):
        poly, r = _obstacle(rng, 0.0, 0.0, cfg)
        ox = rng.uniform(x0 + gap + r, x1 - gap - r)
        oy = rng.uniform(y0 + gap + r, y1 - gap - r)
        if math.hypot(ox, oy) < r + 0.8 or math.hypot(ox - goal[0], oy - goal[1]) < r + 0.8:
            continue
        if any(math.hypot(ox - px, oy - py) < r + pr + gap for px, py, pr in placed):
            continue
        placed.append((ox, oy, r))
        obstacles.append([(ox + u, oy + v) for u, v in poly])
    lay = _Layout([_box(0, 0, 0, x0, x1, y0, y1)], obstacles, (0.0, 0.0), goal)
    return lay


def _min_gap(segments: NDArray[np.float64], polys: Sequence[Poly], walls: int) -> float:
    """Smallest distance between two obstacle polygons or an obstacle and the first
    ``walls`` (boundary) segments: vertex-to-edge distances both ways."""

    def pt_seg(p: Vec, s: NDArray[np.float64]) -> float:
        ax, ay, bx, by = s
        ex, ey = bx - ax, by - ay
        tt = min(max(((p[0] - ax) * ex + (p[1] - ay) * ey) / (ex * ex + ey * ey), 0.0), 1.0)
        return math.hypot(p[0] - ax - tt * ex, p[1] - ay - tt * ey)

    def edges(p: Poly) -> list[NDArray[np.float64]]:
        return [np.array([*a, *b]) for a, b in zip(p, p[1:] + p[:1], strict=True)]

    best = math.inf
    wall_segs = list(segments[:walls])
    for i, p in enumerate(polys):
        for s in wall_segs:
            best = min(best, *(pt_seg(v, s) for v in p))
        for q in polys[i + 1 :]:
            eq, ep = edges(q), edges(p)
            best = min(best, *(pt_seg(v, s) for v in p for s in eq))
            best = min(best, *(pt_seg(v, s) for v in q for s in ep))
    return best


def _build(seed: int, family: str, cfg: FamilyConfig, name: str) -> GenWorld:
    rng = random.Random(f"{family}:{seed}")
    for _ in range(200):
        if family == "office":
            lay = _corridors(rng, cfg, diagonal=False)
        elif family == "diagonal":
            lay = _corridors(rng, cfg, diagonal=True)
        elif family == "trap":
            lay = _trap(rng, cfg)
        else:
            lay = _clutter(rng, cfg)
        if lay is None:
            continue
        walls = np.array(union_boundary(lay.free), dtype=np.float64).reshape(-1, 4)
        obst = [
            np.array([[*a, *b] for a, b in zip(p, p[1:] + p[:1], strict=True)])
            for p in lay.obstacles
        ]
        seg = np.vstack([walls, *obst]) if obst else walls
        phi = rng.uniform(0.0, math.tau) if cfg.rotate else 0.0
        c, s = math.cos(phi), math.sin(phi)
        seg = _rotate_segments(seg, c, s)
        free = [[_rot(p, c, s) for p in f] for f in lay.free]
        obs = [[_rot(p, c, s) for p in f] for f in lay.obstacles]
        goal = _rot(lay.goal, c, s)
        ras = disc_raster(seg, _polys_inside(free, obs), cfg.robot_radius + cfg.margin, cfg.cell)
        path = shortest_path(ras, (0.0, 0.0), goal)
        if path is None:
            continue
        heading = math.remainder(
            lay.heading + phi + rng.uniform(-cfg.heading_spread, cfg.heading_spread), math.tau
        )
        return GenWorld(
            segments=seg,
            start=(0.0, 0.0, heading),
            goal=goal,
            name=name,
            family=family,
            seed=seed,
            shortest_path=path_length(path),
            path=tuple(path),
            rotation=phi,
            dead_end=_rot(lay.dead_end, c, s) if lay.dead_end is not None else None,
            obstacles=len(lay.obstacles),
            min_gap=_min_gap(walls, lay.obstacles, len(walls)) if family == "clutter" else math.nan,
        )
    raise RuntimeError(f"no valid {family} world for seed {seed}")


def generate_world(
    seed: int,
    config: GenConfig | FamilyConfig | None = None,
    name: str | None = None,
    *,
    family: str = "classic",
) -> GenWorld:
    """A world of ``family`` (FAMILIES) with a verified-reachable goal and its shortest path
    length, deterministic per (family, seed). ``config`` is a GenConfig for ``classic`` and
    ``rotated``, a FamilyConfig for the others (None: defaults). ``classic`` gives the same
    worlds as before the families existed; ``rotated`` is the classic world of the same seed
    turned by a uniform angle about its start, with a uniform start heading."""
    if family not in FAMILIES:
        raise ValueError(f"family {family!r}: expected one of {FAMILIES}")
    if family == "classic":
        if config is not None and not isinstance(config, GenConfig):
            raise TypeError("the classic family takes a GenConfig")
        cfg = config or GenConfig()
        w, grid = _classic(seed, cfg, name or f"gen{seed}")

        def inside(x: NDArray[np.float64], y: NDArray[np.float64]) -> Grid:
            c = np.clip(np.floor((x - ORIGIN) / CELL).astype(int), 0, SIZE - 1)
            r = np.clip(np.floor((y - ORIGIN) / CELL).astype(int), 0, SIZE - 1)
            return grid[r, c]

        ras = disc_raster(w.segments, inside, cfg.robot_radius + 0.05, 0.05)
        goal = w.goal
        assert goal is not None
        path = shortest_path(ras, (w.start[0], w.start[1]), goal)
        return GenWorld(
            segments=w.segments,
            start=w.start,
            goal=goal,
            name=w.name,
            family="classic",
            seed=seed,
            shortest_path=path_length(path) if path is not None else math.nan,
            path=tuple(path or ()),
        )
    if family == "rotated":
        if config is not None and not isinstance(config, GenConfig):
            raise TypeError("the rotated family takes a GenConfig")
        base = generate_world(seed, config, name or f"rotated{seed}")
        rng = random.Random(f"rotated:{seed}")
        phi = rng.uniform(0.0, math.tau)
        c, s = math.cos(phi), math.sin(phi)
        seg = base.segments
        goal = base.goal
        assert goal is not None
        return GenWorld(
            segments=_rotate_segments(seg, c, s),
            start=(0.0, 0.0, rng.uniform(-math.pi, math.pi)),
            goal=_rot(goal, c, s),
            name=base.name,
            family="rotated",
            seed=seed,
            shortest_path=base.shortest_path,
            path=tuple(_rot(p, c, s) for p in base.path),
            rotation=phi,
        )
    if config is not None and not isinstance(config, FamilyConfig):
        raise TypeError(f"the {family} family takes a FamilyConfig")
    return _build(seed, family, config or FamilyConfig(), name or f"{family}{seed}")


def generate_suite(
    n: int = 50,
    seed: int = 0,
    config: GenConfig | FamilyConfig | None = None,
    *,
    family: str = "classic",
) -> list[GenWorld]:
    """``n`` worlds with seeds seed*1000 + i (names ``gen{seed}-{i}`` for classic,
    ``{family}{seed}-{i}`` otherwise)."""
    prefix = "gen" if family == "classic" else family
    return [
        generate_world(seed * 1000 + i, config, f"{prefix}{seed}-{i}", family=family)
        for i in range(n)
    ]
