"""2-D line-segment worlds: JSON / `.map` loading, ray casting on a uniform grid, clearance.

Walls are zero-thickness segments (x1, y1, x2, y2) in metres (control notes §2). The JSON format
is documented in `sim_firmware/worlds/README.md`, the MobileRobots `.map` subset in
docs/mapfile.md (parsed by `control.mapfile`). Pure: the only I/O is reading world files.

Several robots in one world: a `RobotObstacles` registry holds every robot's disc; each robot
gets a view (`World.shared`) that sees the *other* robots as small polygons (`ROBOT_SIDES`
edges on the disc). `raycast_ex` hits them (hit index `HIT_ROBOT`), and `segments_near` /
`nearest` include their edges, so the sensors and the collision code need no change.
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .grid import SegmentGrid

if TYPE_CHECKING:
    from control.mapfile import MapData

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Pose = tuple[float, float, float]
# Segment columns: start x, start y, direction x, direction y (end - start), 1 / length².
SegmentArrays = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]

BUNDLED_WORLDS: tuple[str, ...] = ("office", "empty", "corridor")
_TOP_LEVEL_KEYS = {
    "format",
    "name",
    "description",
    "comment",
    "start",
    "goal",
    "segments",
    "boxes",
    "polygons",
}
# Segment end points closer than this are treated as touching (rays through wall joints).
_S_EPS = 1e-9
# Below this many segments brute force beats the grid (bench/bench_sonar.py).
_BRUTE_FORCE_BELOW = 200
HIT_ROBOT = -2  # raycast_ex hit index of a ray stopped by another robot (not a wall index)
ROBOT_SIDES = 12  # edges of the polygon that stands for another robot's disc
MAP_POINT_SIZE = 0.1  # m: a `.map` DATA point becomes a "+" of this size without Resolution:


class HasPose(Protocol):
    @property
    def true_pose(self) -> Pose: ...


class RobotObstacles:
    """The robots of one world as discs (centre = the robot's true pose), shared by the views."""

    def __init__(self) -> None:
        self._members: dict[int, tuple[HasPose, float]] = {}
        c = np.cos(np.linspace(0.0, 2.0 * math.pi, ROBOT_SIDES + 1))
        sn = np.sin(np.linspace(0.0, 2.0 * math.pi, ROBOT_SIDES + 1))
        self._unit = (c[:-1], sn[:-1], c[1:] - c[:-1], sn[1:] - sn[:-1])

    def add(self, key: int, robot: HasPose, radius: float) -> None:
        self._members[key] = (robot, float(radius))

    def remove(self, key: int) -> None:
        self._members.pop(key, None)

    def discs(self, exclude: int | None) -> list[tuple[float, float, float]]:
        out = []
        for k, (robot, r) in self._members.items():
            if k != exclude:
                x, y, _ = robot.true_pose
                out.append((x, y, r))
        return out

    def segments(
        self, exclude: int | None, near: tuple[float, float, float] | None = None
    ) -> SegmentArrays | None:
        """Edge columns of the other robots' polygons (within `near` = (x, y, radius) only)."""
        discs = self.discs(exclude)
        if near is not None:
            qx, qy, qr = near
            discs = [d for d in discs if math.hypot(d[0] - qx, d[1] - qy) <= qr + d[2]]
        if not discs:
            return None
        d = np.array(discs)
        ux, uy, uex, uey = self._unit
        r = d[:, 2:3]
        ax = (d[:, 0:1] + r * ux).ravel()
        ay = (d[:, 1:2] + r * uy).ravel()
        ex = (r * uex).ravel()
        ey = (r * uey).ravel()
        return (ax, ay, ex, ey, 1.0 / (ex * ex + ey * ey))


def _ray_segment(
    px: FloatArray,
    py: FloatArray,
    rdx: FloatArray,
    rdy: FloatArray,
    ex: FloatArray,
    ey: FloatArray,
    max_range: float,
) -> FloatArray:
    """Distance t along each ray o + t d to segment a + s e (p = a - o, s in [0, 1]), inf for
    a miss or past ``max_range``; the arrays broadcast (pairs, or rays x segments):
    t = (p x e) / (d x e), s = (p x d) / (d x e)."""
    denom = rdx * ey - rdy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / denom
        t = (px * ey - py * ex) * inv
        s = (px * rdy - py * rdx) * inv
    ok = (denom != 0.0) & (t >= 0.0) & (t <= max_range) & (s >= -_S_EPS) & (s <= 1.0 + _S_EPS)
    return np.where(ok, t, np.inf)


def _brute(
    arrays: SegmentArrays,
    ox: FloatArray,
    oy: FloatArray,
    dx: FloatArray,
    dy: FloatArray,
    max_range: float,
) -> tuple[FloatArray, IntArray]:
    """Every ray against every segment, broadcast as (M, N) arrays."""
    sax, say, sex, sey, _ = arrays
    px = sax[None, :] - ox[:, None]
    py = say[None, :] - oy[:, None]
    t = _ray_segment(px, py, dx[:, None], dy[:, None], sex[None, :], sey[None, :], max_range)
    hit = np.argmin(t, axis=1)
    dist = np.take_along_axis(t, hit[:, None], axis=1)[:, 0]
    return dist, np.where(np.isfinite(dist), hit, -1).astype(np.int64)


class WorldFormatError(ValueError):
    """A world file or dict is malformed; the message names the source and the field."""


@dataclass(eq=False)
class World:
    """Static 2-D world: `segments` (N, 4) float64 x1 y1 x2 y2 in metres, start pose, goal."""

    segments: FloatArray
    start: Pose = (0.0, 0.0, 0.0)
    goal: tuple[float, float] | None = None
    name: str = "world"
    cell_size: float | None = None  # grid cell (m); None picks one from the segment density
    use_index: bool = True  # False: brute-force ray casting (benchmarks, oracle tests)
    goals: dict[str, tuple[float, float, float]] = field(default_factory=dict)  # .map goals
    _grid: SegmentGrid | None = field(default=None, init=False, repr=False)
    _others: RobotObstacles | None = field(default=None, init=False, repr=False)
    _key: int | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        seg = np.array(self.segments, dtype=np.float64, copy=True).reshape(-1, 4)
        if not np.all(np.isfinite(seg)):
            raise ValueError(f"world {self.name!r}: segments contain non-finite values")
        seg.setflags(write=False)  # the grid index is built from it once
        self.segments = seg
        self.start = (float(self.start[0]), float(self.start[1]), float(self.start[2]))
        if self.goal is not None:
            self.goal = (float(self.goal[0]), float(self.goal[1]))
        d = seg[:, 2:] - seg[:, :2]
        self._ax = np.ascontiguousarray(seg[:, 0])
        self._ay = np.ascontiguousarray(seg[:, 1])
        self._ex = np.ascontiguousarray(d[:, 0])
        self._ey = np.ascontiguousarray(d[:, 1])
        self._len2 = self._ex * self._ex + self._ey * self._ey
        if np.any(self._len2 <= 0.0):
            raise ValueError(f"world {self.name!r}: zero-length segment(s)")
        self._arrays: SegmentArrays = (self._ax, self._ay, self._ex, self._ey, 1.0 / self._len2)
        big = len(seg) >= _BRUTE_FORCE_BELOW or (len(seg) > 0 and self.cell_size is not None)
        if self.use_index and big:
            self._grid = SegmentGrid(seg, self.cell_size)

    def shared(self, obstacles: RobotObstacles, key: int) -> World:
        """A view of this world (same walls and grid) that also sees every robot in
        `obstacles` except `key` (the robot that uses the view)."""
        view = copy.copy(self)
        view._others = obstacles
        view._key = key
        return view

    def with_start(self, start: Pose) -> World:
        """A view of this world (same walls, grid and robots) with another start pose."""
        view = copy.copy(self)
        view.start = (float(start[0]), float(start[1]), float(start[2]))
        return view

    def _robot_segments(self, near: tuple[float, float, float] | None) -> SegmentArrays | None:
        if self._others is None:
            return None
        return self._others.segments(self._key, near)

    # ------------------------------------------------------------------ construction / JSON
    @classmethod
    def from_dict(cls, data: Any, source: str = "<dict>") -> World:
        """Build a world from the JSON object model (see worlds/README.md)."""
        return _parse_world(data, source)

    def to_dict(self) -> dict[str, Any]:
        """JSON object model with boxes and polygons already expanded to `segments`."""
        out: dict[str, Any] = {
            "format": 1,
            "name": self.name,
            "start": list(self.start),
            "segments": [[float(v) for v in row] for row in self.segments],
        }
        if self.goal is not None:
            out["goal"] = list(self.goal)
        return out

    def to_json(self, indent: int | None = 1) -> str:
        return json.dumps(self.to_dict(), indent=indent)

    @property
    def n_segments(self) -> int:
        return int(self.segments.shape[0])

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of all segments (start pose if there are none)."""
        if self.n_segments == 0:
            x, y, _ = self.start
            return (x, y, x, y)
        xs = self.segments[:, 0::2]
        ys = self.segments[:, 1::2]
        return (float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max()))

    # ------------------------------------------------------------------ ray casting
    def raycast(
        self, origins: ArrayLike, angles: ArrayLike, max_range: float, *, index: bool = True
    ) -> FloatArray:
        """Distance along each ray to the first wall, np.inf if none within `max_range`.

        origins (M, 2) m, angles (M,) rad (world frame). `index=False` forces brute force.
        """
        return self.raycast_ex(origins, angles, max_range, index=index)[0]

    def raycast_ex(
        self, origins: ArrayLike, angles: ArrayLike, max_range: float, *, index: bool = True
    ) -> tuple[FloatArray, IntArray]:
        """Like `raycast`, also returning the hit segment index per ray (-1 for no hit)."""
        o = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
        a = np.asarray(angles, dtype=np.float64).reshape(-1)
        if o.shape[0] != a.shape[0]:
            raise ValueError(f"origins has {o.shape[0]} rows but angles has {a.shape[0]}")
        dx = np.cos(a)
        dy = np.sin(a)
        m = a.shape[0]
        if m == 0 or self.n_segments == 0:
            dist, hit = np.full(m, np.inf), np.full(m, -1, dtype=np.int64)
        elif index and self._grid is not None:
            dist, hit = self._grid_hits(o[:, 0], o[:, 1], dx, dy, max_range)
        else:
            dist, hit = self._brute_hits(o[:, 0], o[:, 1], dx, dy, max_range)
        robots = self._robot_segments(None) if m else None
        if robots is not None:
            rd, _ = _brute(robots, o[:, 0], o[:, 1], dx, dy, max_range)
            closer = rd < dist
            dist = np.where(closer, rd, dist)
            hit = np.where(closer, HIT_ROBOT, hit)
        return dist, hit

    def _grid_hits(
        self, ox: FloatArray, oy: FloatArray, dx: FloatArray, dy: FloatArray, max_range: float
    ) -> tuple[FloatArray, IntArray]:
        """Grid candidates in growing passes: a hit within a pass's range is final (every wall
        crossed before it lies in a traversed cell), so only rays without one go on."""
        assert self._grid is not None
        dist = np.full(ox.shape[0], np.inf)
        hit = np.full(ox.shape[0], -1, dtype=np.int64)
        todo = np.arange(ox.shape[0])
        for reach in (4.0 * self._grid.cell, 16.0 * self._grid.cell, max_range):
            r = min(reach, max_range)
            rays, segs = self._grid.candidates(ox[todo], oy[todo], dx[todo], dy[todo], r)
            d, h = self._closest_hits(ox[todo], oy[todo], dx[todo], dy[todo], r, rays, segs)
            dist[todo] = d
            hit[todo] = h
            todo = todo[~np.isfinite(d)]
            if r >= max_range or todo.size == 0:
                break
        return dist, hit

    def _brute_hits(
        self, ox: FloatArray, oy: FloatArray, dx: FloatArray, dy: FloatArray, max_range: float
    ) -> tuple[FloatArray, IntArray]:
        """Every ray against every wall segment."""
        return _brute(self._arrays, ox, oy, dx, dy, max_range)

    def _closest_hits(
        self,
        ox: FloatArray,
        oy: FloatArray,
        dx: FloatArray,
        dy: FloatArray,
        max_range: float,
        ray_ids: IntArray,
        seg_ids: IntArray,
    ) -> tuple[FloatArray, IntArray]:
        """Min hit distance per ray over (ray, segment) candidate pairs, grouped by ray."""
        m = ox.shape[0]
        dist = np.full(m, np.inf)
        hit = np.full(m, -1, dtype=np.int64)
        if ray_ids.size == 0:
            return dist, hit
        px = self._ax[seg_ids] - ox[ray_ids]
        py = self._ay[seg_ids] - oy[ray_ids]
        ex, ey = self._ex[seg_ids], self._ey[seg_ids]
        t = _ray_segment(px, py, dx[ray_ids], dy[ray_ids], ex, ey, max_range)
        # ray_ids is sorted (grouped by ray): reduce each group to its minimum.
        starts = np.flatnonzero(np.r_[True, ray_ids[1:] != ray_ids[:-1]])
        rays = ray_ids[starts]
        dist[rays] = np.minimum.reduceat(t, starts)
        best = np.isfinite(t) & (t == dist[ray_ids])
        hit[ray_ids[best]] = seg_ids[best]
        return dist, hit

    # ------------------------------------------------------------------ proximity
    def _near(self, x: float, y: float, radius: float) -> IntArray | None:
        """Candidate segment indices within `radius` of (x, y); None means all of them."""
        if self._grid is None or not math.isfinite(radius):
            return None
        return self._grid.in_box(x - radius, y - radius, x + radius, y + radius)

    def segments_near(self, x: float, y: float, radius: float) -> SegmentArrays:
        """Columns of a superset of the segments within `radius` of (x, y) (views, no grid),
        other robots' polygon edges included."""
        idx = self._near(x, y, radius)
        if idx is None:
            walls = self._arrays
        else:
            ax, ay, ex, ey, inv = self._arrays
            walls = (ax[idx], ay[idx], ex[idx], ey[idx], inv[idx])
        robots = self._robot_segments((x, y, radius))
        if robots is None:
            return walls
        return tuple(np.concatenate((w, r)) for w, r in zip(walls, robots, strict=True))  # type: ignore[return-value]

    def nearest(
        self, x: float, y: float, radius: float = math.inf
    ) -> tuple[FloatArray, FloatArray, FloatArray, IntArray]:
        """Segments within `radius`: (distance, closest x, closest y, segment index) arrays."""
        idx = self._near(x, y, radius)
        if idx is None:
            ax, ay, ex, ey, l2 = self._ax, self._ay, self._ex, self._ey, self._len2
            idx = np.arange(self.n_segments, dtype=np.int64)
        else:
            ax, ay, ex, ey, l2 = (
                self._ax[idx],
                self._ay[idx],
                self._ex[idx],
                self._ey[idx],
                self._len2[idx],
            )
        robots = self._robot_segments((x, y, radius))
        if robots is not None:
            rax, ray_, rex, rey, rinv = robots
            ax, ay = np.concatenate((ax, rax)), np.concatenate((ay, ray_))
            ex, ey = np.concatenate((ex, rex)), np.concatenate((ey, rey))
            l2 = np.concatenate((l2, 1.0 / rinv))
            idx = np.concatenate((idx, np.full(rax.shape[0], HIT_ROBOT, dtype=np.int64)))
        u = np.clip(((x - ax) * ex + (y - ay) * ey) / l2, 0.0, 1.0)
        qx = ax + u * ex
        qy = ay + u * ey
        d = np.hypot(qx - x, qy - y)
        keep = d <= radius
        return d[keep], qx[keep], qy[keep], idx[keep]

    def clearance(self, x: float, y: float) -> float:
        """Distance from (x, y) to the nearest wall (np.inf in a world without walls)."""
        d = self.nearest(x, y)[0]
        return float(d.min()) if d.size else math.inf

    def collides(self, x: float, y: float, radius: float) -> bool:
        """True if a disc of `radius` at (x, y) touches or overlaps any wall."""
        return bool(self.nearest(x, y, radius)[0].size)


# ---------------------------------------------------------------------- loading
def load_world(name_or_path: str | Path) -> World:
    """Load a bundled world by name (`BUNDLED_WORLDS`), a JSON world file or a MobileRobots
    `.map` file (by suffix; see `world_from_map`) by path."""
    text_name = str(name_or_path)
    if text_name in BUNDLED_WORLDS:
        res = resources.files("sim_firmware").joinpath("worlds", f"{text_name}.json")
        return _load_text(res.read_text(encoding="utf-8"), f"bundled world {text_name!r}")
    path = Path(name_or_path)
    if not path.is_file():
        raise ValueError(
            f"world {text_name!r}: no such file and not a bundled world "
            f"({', '.join(BUNDLED_WORLDS)})"
        )
    if path.suffix.lower() == ".map":
        from control.mapfile import load_map

        return world_from_map(load_map(path))
    return _load_text(path.read_text(encoding="utf-8"), str(path))


def world_from_map(m: MapData, *, points: bool = True) -> World:
    """A world from a parsed `.map`: walls = LINES; each DATA point (if `points`) becomes a
    small "+" obstacle (two crossing segments, as wide as the map's Resolution, else
    MAP_POINT_SIZE) that sonar, laser and collisions see; start = RobotHome (else Dock, else
    the origin); goal = the first Goal/GoalWithHeading; all goals in `World.goals`."""
    rows = [list(s) for s in m.segments]
    if points and m.points:
        h = (m.resolution or MAP_POINT_SIZE) / 2.0
        for x, y in m.points:
            rows.append([x - h, y, x + h, y])
            rows.append([x, y - h, x, y + h])
    goals = m.goals
    first = next(iter(goals.values()), None)
    return World(
        segments=np.array(rows, dtype=np.float64).reshape(-1, 4),
        start=m.home or (0.0, 0.0, 0.0),
        goal=(first[0], first[1]) if first is not None else None,
        name=Path(m.source).stem,
        goals=dict(goals),
    )


def map_text(world: World, goals: dict[str, tuple[float, float, float]] | None = None) -> str:
    """The world as a MobileRobots `.map` text (the inverse of `world_from_map`): its walls as
    LINES, its start as the RobotHome, its goals (``goals``, else `World.goals`, else the world's
    goal as "Goal1") as Goal Cairns; mm and degrees, as the format has them."""

    def mm(v: float) -> str:
        return f"{round(v * 1000.0):d}"

    if goals is None:
        goals = dict(world.goals)
        if not goals and world.goal is not None:
            goals = {"Goal1": (world.goal[0], world.goal[1], 0.0)}
    x0, y0, x1, y1 = world.bounds
    sx, sy, sth = world.start
    lines = [
        "2D-Map",
        f"MinPos: {mm(x0)} {mm(y0)}",
        f"MaxPos: {mm(x1)} {mm(y1)}",
        "NumPoints: 0",
        f"LineMinPos: {mm(x0)} {mm(y0)}",
        f"LineMaxPos: {mm(x1)} {mm(y1)}",
        f"NumLines: {world.n_segments}",
        f'Cairn: RobotHome {mm(sx)} {mm(sy)} {math.degrees(sth):.1f} "" ICON "home"',
    ]
    for name, (gx, gy, _th) in goals.items():
        lines.append(f'Cairn: Goal {mm(gx)} {mm(gy)} 0 "" ICON "{name}"')
    lines.append("LINES")
    lines += [" ".join(mm(v) for v in row) for row in world.segments]
    return "\n".join(lines) + "\n"


def _load_text(text: str, source: str) -> World:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise WorldFormatError(
            f"{source}: invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}"
        ) from None
    return _parse_world(data, source)


def _numbers(value: Any, n: int | None, where: str) -> list[float]:
    """A list of `n` finite numbers (any length if n is None), else WorldFormatError."""
    ok = isinstance(value, list | tuple) and all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in value
    )
    if not ok or (n is not None and len(value) != n):
        want = f"{n} numbers" if n is not None else "a list of numbers"
        raise WorldFormatError(f"{where}: expected {want}, got {value!r}")
    out = [float(v) for v in value]
    if not all(math.isfinite(v) for v in out):
        raise WorldFormatError(f"{where}: non-finite number in {value!r}")
    return out


def _list_field(data: dict[str, Any], key: str, source: str) -> list[Any]:
    value = data.get(key, [])
    if not isinstance(value, list):
        raise WorldFormatError(f"{source}: field '{key}': expected a list, got {value!r}")
    return value


def _parse_world(data: Any, source: str) -> World:
    if not isinstance(data, dict):
        raise WorldFormatError(f"{source}: top level must be a JSON object")
    unknown = sorted(set(data) - _TOP_LEVEL_KEYS)
    if unknown:
        raise WorldFormatError(
            f"{source}: unknown field(s) {unknown}; allowed: {sorted(_TOP_LEVEL_KEYS)}"
        )
    if data.get("format", 1) != 1:
        raise WorldFormatError(f"{source}: field 'format': only format 1 is supported")
    name = data.get("name", Path(source).stem if source != "<dict>" else "world")
    if not isinstance(name, str) or not name:
        raise WorldFormatError(f"{source}: field 'name': expected a non-empty string")

    rows: list[list[float]] = []
    for i, seg in enumerate(_list_field(data, "segments", source)):
        x1, y1, x2, y2 = _numbers(seg, 4, f"{source}: field 'segments[{i}]'")
        if x1 == x2 and y1 == y2:
            raise WorldFormatError(f"{source}: field 'segments[{i}]': zero-length segment")
        rows.append([x1, y1, x2, y2])
    for i, box in enumerate(_list_field(data, "boxes", source)):
        x0, y0, x1, y1 = _numbers(box, 4, f"{source}: field 'boxes[{i}]'")
        if not (x1 > x0 and y1 > y0):
            raise WorldFormatError(
                f"{source}: field 'boxes[{i}]': need x_min < x_max and y_min < y_max"
            )
        # Counter-clockwise from (x_min, y_min), as the control notes list the obstacle.
        rows += [[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]]
    for i, poly in enumerate(_list_field(data, "polygons", source)):
        where = f"{source}: field 'polygons[{i}]"
        if not isinstance(poly, list) or len(poly) < 3:
            raise WorldFormatError(f"{where}': expected a list of >= 3 [x, y] vertices")
        pts = [_numbers(p, 2, f"{where}[{j}]'") for j, p in enumerate(poly)]
        for j, (p, q) in enumerate(zip(pts, pts[1:] + pts[:1], strict=True)):
            if p == q:
                raise WorldFormatError(f"{where}[{j}]': repeated vertex")
            rows.append([p[0], p[1], q[0], q[1]])

    start = data.get("start", [0.0, 0.0, 0.0])
    sx, sy, sth = _numbers(start, 3, f"{source}: field 'start' ([x, y, theta_rad])")
    goal_raw = data.get("goal")
    goal = None
    if goal_raw is not None:
        gx, gy = _numbers(goal_raw, 2, f"{source}: field 'goal' ([x, y])")
        goal = (gx, gy)
    seg = np.array(rows, dtype=np.float64).reshape(-1, 4)
    return World(segments=seg, start=(sx, sy, sth), goal=goal, name=name)
