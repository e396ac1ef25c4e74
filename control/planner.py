"""Global path planning on an occupancy grid: A* over a coarse cost grid (docs/planning.md).

The 5 cm occupancy grid is pooled to ``cell`` (10 cm) planning cells (a planning cell is
occupied if any of its fine cells is). Obstacles are inflated: cells closer than ``lethal``
to an obstacle are impassable (the robot radius, a little less: sonar walls are blurred), cells
within ``inflate`` cost ``inflate_cost`` extra per metre, within ``soft`` ``soft_cost`` extra;
unknown cells cost ``unknown_cost`` per metre instead of 1. A* (8-connected, octile heuristic)
runs inside the bounding box of robot, goal and the known part of the grid plus ``pad``, with
at most ``max_expand`` expansions (the CPU budget of one plan: ~15 us per expansion here).

``Replanner`` decides when to plan: a new goal, every ``period`` s, or sooner (not before
``min_period`` s) when an impassable cell appears on the current path or the robot is
``off_path`` away from it; it hands out the waypoint: the farthest path point within
``lookahead`` metres that is in line of sight on the lethal map.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from .occupancy import OccupancyGrid

BoolArray = NDArray[np.bool_]
FloatArray = NDArray[np.float64]
Point = tuple[float, float]
_SQ2 = math.sqrt(2.0)
ESCAPE_COST = 20.0  # per planning cell: a lethal cell next to the robot (it may sit there)


@dataclass(frozen=True, slots=True)
class PlannerConfig:
    cell: float = 0.1  # m, planning cell (a whole multiple of the grid's cell)
    lethal: float = 0.2  # m, impassable within this of an obstacle
    lethal_relaxed: float = 0.1  # m, ... in the second search after one found no path
    inflate: float = 0.35  # m ...
    inflate_cost: float = 8.0  # ... extra cost per metre within it
    soft: float = 0.6  # m ...
    soft_cost: float = 1.5  # ... extra cost per metre within it
    unknown_cost: float = 1.3  # per metre through unknown cells (free: 1)
    pad: float = 3.0  # m, search box beyond robot, goal and the known cells
    max_expand: int = 60000  # A* expansions per plan (then: no path)
    step_expand: int = 600  # ... per control cycle (the per-cycle CPU budget of a search)
    weight: float = 2.0  # weighted A*: heuristic x this (paths at most 2 x the cheapest)
    check_range: float = 4.0  # m, the path is checked for new obstacles this far ahead ...
    check_every: int = 2  # ... every this many cycles
    period: float = 2.0  # s, replan at least this often
    min_period: float = 0.5  # s, ... and not more often than this
    off_path: float = 0.6  # m, replan when the robot is this far from the path
    lookahead: float = 1.2  # m, waypoint distance along the path
    # a periodic replan keeps the path in hand unless the new one is cheaper (both priced on
    # the new cost grid) by this fraction: near-equal routes must not take turns (None: off)
    hysteresis: float | None = 0.2


@dataclass(slots=True)
class Plan:
    path: list[Point]  # world points, start to goal (empty: no path)
    expanded: int
    found: bool


def remaining_length(path: Sequence[tuple[float, float]], xy: tuple[float, float]) -> float:
    """Distance from ``xy`` to the nearest point of ``path`` (a polyline ending at the goal),
    plus the path's length from there to its end."""
    if len(path) < 2:
        return math.dist(xy, path[0]) if path else 0.0
    best, seg, near = math.inf, 0, path[0]
    for i in range(len(path) - 1):
        (ax, ay), (bx, by) = path[i], path[i + 1]
        dx, dy = bx - ax, by - ay
        n2 = dx * dx + dy * dy
        t = 0.0 if n2 <= 0.0 else min(max(((xy[0] - ax) * dx + (xy[1] - ay) * dy) / n2, 0.0), 1.0)
        q = (ax + t * dx, ay + t * dy)
        d = math.dist(xy, q)
        if d < best:
            best, seg, near = d, i, q
    rest = math.dist(near, path[seg + 1])
    rest += sum((math.dist(path[k], path[k + 1]) for k in range(seg + 1, len(path) - 1)), 0.0)
    return best + rest


def dilate_square(mask: BoolArray, r: int) -> BoolArray:
    """Cells within Chebyshev distance ``r`` (cells) of a True cell: separable shift-ORs
    (square windows compose: dilating by r1 then r2 is dilating by r1 + r2)."""
    out = mask.copy()
    for _ in range(max(0, r)):
        out[1:, :] |= mask_rows(out)[0]
        out[:-1, :] |= mask_rows(out)[1]
    for _ in range(max(0, r)):
        left, right = out[:, :-1].copy(), out[:, 1:].copy()
        out[:, 1:] |= left
        out[:, :-1] |= right
    return out


def mask_rows(m: BoolArray) -> tuple[BoolArray, BoolArray]:
    """(rows shifted down, rows shifted up) copies, for one dilation step along axis 0."""
    return m[:-1, :].copy(), m[1:, :].copy()


class CostGrid:
    """The planning view of an occupancy grid (or of several: a given map plus the online grid),
    over a window (rows/cols of planning cells) of it."""

    def __init__(
        self,
        occupied: BoolArray,
        known: BoolArray,
        x0: float,
        y0: float,
        cell: float,
        cfg: PlannerConfig,
    ) -> None:
        self.cfg, self.x0, self.y0, self.cell = cfg, x0, y0, cell
        self.shape = occupied.shape
        r_l, r_i, r_s = (round(v / cell) for v in (cfg.lethal, cfg.inflate, cfg.soft))
        lethal = dilate_square(occupied, r_l)
        infl = dilate_square(lethal, max(r_i - r_l, 0))
        soft = dilate_square(infl, max(r_s - max(r_i, r_l), 0))
        cost = np.where(known, 1.0, cfg.unknown_cost)
        cost = cost + cfg.soft_cost * soft + cfg.inflate_cost * infl
        self.lethal = lethal
        self.cost = np.where(lethal, np.inf, cost)

    def rc(self, p: Point) -> tuple[int, int]:
        return (
            math.floor((p[1] - self.y0) / self.cell),
            math.floor((p[0] - self.x0) / self.cell),
        )

    def xy(self, r: int, c: int) -> Point:
        return (self.x0 + (c + 0.5) * self.cell, self.y0 + (r + 0.5) * self.cell)

    def inside(self, r: int, c: int) -> bool:
        return 0 <= r < self.shape[0] and 0 <= c < self.shape[1]

    def line_free(self, a: Point, b: Point) -> bool:
        """No lethal cell on the segment a-b (sampled every half cell)."""
        n = max(2, math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / (0.5 * self.cell)) + 1)
        t = np.linspace(0.0, 1.0, n)
        r = np.floor((a[1] + t * (b[1] - a[1]) - self.y0) / self.cell).astype(np.int64)
        c = np.floor((a[0] + t * (b[0] - a[0]) - self.x0) / self.cell).astype(np.int64)
        ok = (r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1])
        return not bool(self.lethal[r[ok], c[ok]].any())

    def path_cost(self, path: Sequence[Point], start: Point) -> float:
        """Cost of following ``path`` (world points) on this grid, as ``Search`` prices a
        step; lethal cells within ``lethal`` + a cell of ``start`` cost ``ESCAPE_COST`` (the
        robot may sit in the inflation), elsewhere they make it infinite; cells outside cost as
        unknown."""
        if len(path) < 2:
            return 0.0
        near = self.cfg.lethal + self.cell
        prices = []
        for p in path:
            r, c = self.rc(p)
            v = float(self.cost[r, c]) if self.inside(r, c) else self.cfg.unknown_cost
            if v == math.inf and math.dist(p, start) <= near:
                v = ESCAPE_COST
            prices.append(v)
        return sum(
            (
                math.dist(path[i], path[i + 1]) / self.cell * 0.5 * (prices[i] + prices[i + 1])
                for i in range(len(path) - 1)
            ),
            0.0,
        )

    def astar(self, start: Point, goal: Point, weight: float = 1.0) -> Plan:
        """A* from start to goal to completion (see ``Search``)."""
        search = Search(self, start, goal, weight, 10**9)
        search.run(self.cfg.max_expand)
        return search.result()


class Search:
    """A resumable A* on a ``CostGrid`` snapshot: ``run(n)`` expands at most n cells, so a plan
    can be spread over several control cycles. Lethal start and goal cells are allowed (the
    robot may sit in the inflation, a goal may lie near a wall). ``weight`` > 1 inflates the
    octile heuristic (weighted A*: fewer expansions, a path at most ``weight`` x optimal)."""

    _NBRS = (
        (-1, 0, 1.0),
        (1, 0, 1.0),
        (0, -1, 1.0),
        (0, 1, 1.0),
        (-1, -1, _SQ2),
        (-1, 1, _SQ2),
        (1, -1, _SQ2),
        (1, 1, _SQ2),
    )

    def __init__(
        self, grid: CostGrid, start: Point, goal: Point, weight: float = 1.0, limit: int = 0
    ) -> None:
        self.grid, self.start, self.goal = grid, start, goal
        self.weight = weight
        self.limit = limit or grid.cfg.max_expand
        h, w = grid.shape
        s, g = grid.rc(start), grid.rc(goal)
        self.expanded = 0
        self.done = False
        self.found = False
        if not (grid.inside(*s) and grid.inside(*g)):
            self.done = True
            return
        cost = grid.cost.copy()
        rad = math.ceil(grid.cfg.lethal / grid.cell) + 1  # escape from a lethal start
        sub = cost[max(s[0] - rad, 0) : s[0] + rad + 1, max(s[1] - rad, 0) : s[1] + rad + 1]
        sub[~np.isfinite(sub)] = ESCAPE_COST
        if not math.isfinite(cost[g]):
            cost[g] = ESCAPE_COST
        self._w = w
        self._h = h
        self._flat = cost.ravel().tolist()
        self._gi = g[0] * w + g[1]
        self._g = g
        si = s[0] * w + s[1]
        n = h * w
        self._dist = [math.inf] * n
        self._dist[si] = 0.0
        self._parent = [-1] * n
        self._closed = bytearray(n)
        self._heap: list[tuple[float, int]] = [(0.0, si)]

    def run(self, budget: int) -> bool:
        """Expand up to ``budget`` cells; True once the search is over (found or failed)."""
        if self.done:
            return True
        heap, dist, parent, closed, flat = (
            self._heap,
            self._dist,
            self._parent,
            self._closed,
            self._flat,
        )
        h, w, gi = self._h, self._w, self._gi
        gr, gc = self._g
        wt = self.weight
        k = _SQ2 - 1.0
        pop, push = heapq.heappop, heapq.heappush
        stop = min(self.expanded + budget, self.limit)
        expanded = self.expanded
        while heap:
            if expanded >= stop:
                self.expanded = expanded
                if expanded >= self.limit:
                    self.done = True
                return self.done
            _, u = pop(heap)
            if closed[u]:
                continue
            if u == gi:
                self.found = True
                break
            closed[u] = 1
            expanded += 1
            ur, uc = divmod(u, w)
            du = dist[u]
            cu = flat[u]
            for dr, dc, step in self._NBRS:
                vr, vc = ur + dr, uc + dc
                if vr < 0 or vr >= h or vc < 0 or vc >= w:
                    continue
                v = vr * w + vc
                cv = flat[v]
                if cv == math.inf or closed[v]:
                    continue
                nd = du + step * 0.5 * (cu + cv)
                if nd < dist[v]:
                    dist[v] = nd
                    parent[v] = u
                    ar, ac = abs(vr - gr), abs(vc - gc)
                    hh = (ar + k * ac) if ar > ac else (ac + k * ar)
                    push(heap, (nd + wt * hh, v))
        self.expanded = expanded
        self.done = True
        return True

    def result(self) -> Plan:
        if not self.found:
            return Plan([], self.expanded, False)
        cells: list[int] = []
        u = self._gi
        while u != -1:
            cells.append(u)
            u = self._parent[u]
        cells.reverse()
        path = [self.grid.xy(*divmod(c, self._w)) for c in cells]
        path[-1] = (float(self.goal[0]), float(self.goal[1]))
        return Plan(path, self.expanded, True)


def cost_grid(
    grids: list[OccupancyGrid],
    cfg: PlannerConfig,
    box: tuple[float, float, float, float],
) -> CostGrid:
    """Pool one or more occupancy grids (same cell and alignment) to planning cells inside
    ``box`` = (x_min, y_min, x_max, y_max), clipped to the first grid's window."""
    g0 = grids[0]
    f = max(1, round(cfg.cell / g0.cfg.cell))
    cell = f * g0.cfg.cell
    n = g0.n // f  # planning cells per side of the window
    x_lo = max(0, math.floor((box[0] - g0.x0) / cell))
    y_lo = max(0, math.floor((box[1] - g0.y0) / cell))
    x_hi = min(n, math.ceil((box[2] - g0.x0) / cell))
    y_hi = min(n, math.ceil((box[3] - g0.y0) / cell))
    x_hi, y_hi = max(x_hi, x_lo + 1), max(y_hi, y_lo + 1)
    occ = np.zeros((y_hi - y_lo, x_hi - x_lo), dtype=bool)
    known = np.zeros_like(occ)
    for g in grids:
        if g.n != g0.n or g.x0 != g0.x0 or g.y0 != g0.y0:
            raise ValueError("cost_grid: the occupancy grids must share one window")
        sl = g.log_odds[y_lo * f : y_hi * f, x_lo * f : x_hi * f]
        o = sl > g.cfg.occupied
        k = o | (sl < g.cfg.free)
        for a in range(f):  # OR over the f x f fine cells of each planning cell
            for b in range(f):
                occ |= o[a::f, b::f]
                known |= k[a::f, b::f]
    return CostGrid(occ, known, g0.x0 + x_lo * cell, g0.y0 + y_lo * cell, cell, cfg)


def known_box(grid: OccupancyGrid) -> tuple[float, float, float, float] | None:
    """Bounding box of the grid's known cells, or None; searched only inside the box the grid
    has touched (``OccupancyGrid.touched``)."""
    t = grid.touched
    if t is None:
        return None
    i0, j0, i1, j1 = t
    k = np.zeros(grid.log_odds.shape, dtype=bool)
    sl = grid.log_odds[i0:i1, j0:j1]
    k[i0:i1, j0:j1] = (sl > grid.cfg.occupied) | (sl < grid.cfg.free)
    rows = np.flatnonzero(k.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(k.any(axis=0))
    c = grid.cfg.cell
    return (
        grid.x0 + cols[0] * c,
        grid.y0 + rows[0] * c,
        grid.x0 + (cols[-1] + 1) * c,
        grid.y0 + (rows[-1] + 1) * c,
    )


class Replanner:
    """When to plan, and the waypoint for the local controllers (module docstring). A plan is
    searched in slices of ``step_expand`` expansions per control cycle (the per-cycle CPU
    budget); the previous path is followed until the new one is ready."""

    def __init__(self, cfg: PlannerConfig | None = None) -> None:
        self.cfg = cfg or PlannerConfig()
        self.reset()

    def reset(self) -> None:
        self.path: list[Point] = []
        self._xy = np.zeros((0, 2))  # the path as an array
        self.costs: CostGrid | None = None
        self.goal: Point | None = None
        self.t = 0.0
        self.t_plan = -math.inf
        self.plans = 0
        self.last_expanded = 0
        self.found = False
        self.search: Search | None = None
        self.fallback_used = 0  # retries of the current plan (no path found)
        self._cycle = 0
        self._from: Point = (0.0, 0.0)  # where the search in progress started

    def _due(self, pos: Point, goal: Point, blocked: bool) -> bool:
        cfg = self.cfg
        since = self.t - self.t_plan
        if self.goal is None or math.hypot(goal[0] - self.goal[0], goal[1] - self.goal[1]) > 1e-6:
            return True
        if since >= cfg.period:
            return True
        if since < cfg.min_period:
            return False
        if not self.path or blocked:
            return True
        return self._off_path(pos) > cfg.off_path

    def _nearest(self, pos: Point) -> tuple[int, float]:
        """Index of the path point nearest ``pos``, and its distance."""
        p = self._xy
        near = np.hypot(p[:, 0] - pos[0], p[:, 1] - pos[1])
        k = int(np.argmin(near))
        return k, float(near[k])

    def _off_path(self, pos: Point) -> float:
        return self._nearest(pos)[1]

    def step(
        self,
        grids: list[OccupancyGrid],
        pos: Point,
        goal: Point,
        dt: float,
        fallback: list[OccupancyGrid] | None = None,
    ) -> Point:
        """Start a plan if due, advance the one in progress; return the waypoint (the goal
        itself while there is no path). When a search on ``grids`` finds no path, one on
        ``fallback`` (e.g. the given map alone, without the online grid's phantoms) follows."""
        self.t += dt
        new_goal = self.goal is None or goal != self.goal
        self._cycle += 1
        if self.search is None or new_goal:
            if new_goal:
                self.path = []
                self._xy = np.zeros((0, 2))
            # the path ahead is checked every check_every cycles (the grid changes gradually)
            check = self._cycle % self.cfg.check_every == 0
            if self._due(pos, goal, check and self._path_blocked(grids, pos)):
                self.begin(grids, pos, goal)
                self.fallback_used = 0
        if self.search is not None and self.search.run(self.cfg.step_expand):
            retry = not self.search.found and not self.fallback_used
            self._finish(keep_old=retry)  # the old path is followed while the retry runs
            if retry:
                # no path: once more on the given map alone (sonar phantoms must not close a
                # door the map knows), or, without a map, with the lethal margin relaxed (the
                # sonar's smear of a door frame may close a door the robot fits through)
                self.fallback_used = 1
                if fallback:
                    self.begin(fallback, pos, goal)
                else:
                    self.begin(grids, pos, goal, replace(self.cfg, lethal=self.cfg.lethal_relaxed))
        return self.waypoint(pos, goal)

    def begin(
        self,
        grids: list[OccupancyGrid],
        pos: Point,
        goal: Point,
        cfg: PlannerConfig | None = None,
    ) -> None:
        """Snapshot the grids into a cost grid and start a search from ``pos``."""
        cfg = cfg or self.cfg
        boxes = [b for b in (known_box(g) for g in grids) if b is not None]
        xs = [pos[0], goal[0], *(b[0] for b in boxes), *(b[2] for b in boxes)]
        ys = [pos[1], goal[1], *(b[1] for b in boxes), *(b[3] for b in boxes)]
        box = (min(xs) - cfg.pad, min(ys) - cfg.pad, max(xs) + cfg.pad, max(ys) + cfg.pad)
        self._pending = cost_grid(grids, cfg, box)
        self.search = Search(self._pending, pos, goal, cfg.weight)
        self._from = pos
        self.goal = goal
        self.t_plan = self.t

    def plan(self, grids: list[OccupancyGrid], pos: Point, goal: Point) -> None:
        """Plan to completion now (tests, tools)."""
        self.begin(grids, pos, goal)
        assert self.search is not None
        self.search.run(self.cfg.max_expand)
        self._finish()

    def _finish(self, keep_old: bool = False) -> None:
        assert self.search is not None
        res = self.search.result()
        if res.found and self._keeps(res.path):
            self.costs = self._pending  # the path in hand, checked on the new grid
        elif res.found or not keep_old:
            self.costs = self._pending
            self.path = res.path
            self._xy = np.asarray(res.path, dtype=np.float64).reshape(-1, 2)
        self.found = res.found
        self.plans += 1
        self.last_expanded = res.expanded
        self.search = None

    def _keeps(self, new: list[Point]) -> bool:
        """The path in hand stays (``hysteresis``) if it still leads to this goal, the robot
        is on it, and on the new cost grid it costs at most (1 + hysteresis) x the new path."""
        h, old = self.cfg.hysteresis, self.path
        if h is None or len(old) < 2 or old[-1] != new[-1]:
            return False
        pos = self._from
        k, off = self._nearest(pos)
        if off > self.cfg.off_path:
            return False
        grid = self._pending
        rest = [pos, *old[k + 1 :]]
        return grid.path_cost(rest, pos) <= (1.0 + h) * grid.path_cost(new, pos)

    def _path_blocked(self, grids: list[OccupancyGrid], pos: Point) -> bool:
        """An obstacle appeared near the path ahead, within ``check_range`` of the robot (only
        there can the sonar have changed the grid): occupied fine cells at the path points and
        at +-lethal/2 around them, checked without rebuilding the cost grid."""
        if not self.path:
            return False
        p = self._xy
        near = np.hypot(p[:, 0] - pos[0], p[:, 1] - pos[1])
        k = int(np.argmin(near))
        p = p[k:][near[k:] < self.cfg.check_range]
        if p.shape[0] == 0:
            return False
        for g in grids:
            h = 0.5 * self.cfg.lethal
            ox = np.array([-h, 0.0, h, -h, 0.0, h, -h, 0.0, h])
            oy = np.array([-h, -h, -h, 0.0, 0.0, 0.0, h, h, h])
            r, c = g.index((p[:, 0:1] + ox).ravel(), (p[:, 1:2] + oy).ravel())
            ok = (r >= 0) & (r < g.n) & (c >= 0) & (c < g.n)
            if bool((g.log_odds[r[ok], c[ok]] > g.cfg.occupied).any()):
                return True
        return False

    def waypoint(self, pos: Point, goal: Point) -> Point:
        """Farthest path point within ``lookahead`` (along the path from its point nearest the
        robot) in line of sight; the goal if there is no path."""
        if not self.path or self.costs is None:
            return goal
        p = self._xy
        k = self._nearest(pos)[0]
        seg = np.hypot(np.diff(p[k:, 0]), np.diff(p[k:, 1]))
        along = np.r_[0.0, np.cumsum(seg)]
        last = k + int(np.searchsorted(along, self.cfg.lookahead, side="right")) - 1
        last = max(min(last, len(p) - 1), k)
        for j in range(last, k, -1):
            q = (float(p[j, 0]), float(p[j, 1]))
            if self.costs.line_free(pos, q):
                return q
        j = min(k + 1, len(p) - 1)
        return (float(p[j, 0]), float(p[j, 1]))


__all__ = [
    "CostGrid",
    "Plan",
    "PlannerConfig",
    "Replanner",
    "Search",
    "cost_grid",
    "dilate_square",
    "known_box",
]
