"""Seeded procedural worlds: corridors, junctions, rooms with doors, boxes.

Free space is painted on a 0.1 m occupancy grid as a union of rectangles (corridor legs,
dead-end branches, rooms, door gaps); boxes are painted back as occupied cells. Walls are the
free/occupied cell boundaries merged into maximal segments. The start and the goal are
verified connected by a grid BFS for a disc of ``robot_radius`` + ``margin``.
"""

from __future__ import annotations

import math
import random
from collections import deque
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


def _try_generate(rng: random.Random, cfg: GenConfig, name: str) -> World | None:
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
    return World(segments=segments_from_grid(free), start=start, goal=goal, name=name)


def generate_world(seed: int, config: GenConfig | None = None, name: str | None = None) -> World:
    """A ``sim_firmware.world.World`` with a verified-reachable goal, deterministic per seed."""
    cfg = config or GenConfig()
    rng = random.Random(seed)
    for _ in range(200):
        w = _try_generate(rng, cfg, name or f"gen{seed}")
        if w is not None:
            return w
    raise RuntimeError(f"no valid world for seed {seed}")


def generate_suite(n: int = 50, seed: int = 0, config: GenConfig | None = None) -> list[World]:
    """``n`` worlds with seeds seed*1000 + i."""
    return [generate_world(seed * 1000 + i, config, f"gen{seed}-{i}") for i in range(n)]
