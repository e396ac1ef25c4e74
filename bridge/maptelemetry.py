"""``<p>/map`` and ``<p>/path``: the planned navigator's grid and path, off the hot path.

The loop calls ``MapTelemetry.publish`` after the cycle's command went out (bridge/loop.py).

* ``map``: at most once per ``MAP_PERIOD`` (simulated) seconds, and only when a grid changed
  (its ``version`` or window) and the encoded bytes differ from the last ones sent. The grid
  published is the part of the window anything was written to (``OccupancyGrid.touched`` of
  the sonar grid and of the given map's grid), the map's walls merged over the sonar grid
  (a cell the map holds occupied stays occupied, as the planner sees it). Encoding: log-odds ->
  uint8 by one table look-up (0..100 = occupancy %, 255 = never observed), zlib level 1,
  base64 (``messages.MapMsg``). Cost measured in ``bench/loop_timing.py --mode planned``.
* ``path``: when the path, the waypoint's presence or the goal changes; an empty path once the
  goal ended.

It also fills ``Nav.localizer`` and, with a map (MCL), the pose and covariance between goals.
Reads the navigator's public state only (``PlannedNavigator.grid``, ``.map_grid``, ``.mcl``,
``PlannedDiagnostics.path``/``waypoint``); paper mode publishes neither key.
"""

from __future__ import annotations

import base64
import math
import zlib
from typing import Any

import numpy as np
from numpy.typing import NDArray

from control.occupancy import OccupancyGrid
from control.outcome import position_sigma
from control.planned import PlannedDiagnostics, PlannedNavigator
from control.planner import remaining_length

from .messages import MapMsg, Nav, PathMsg

MAP_PERIOD = 1.0  # s (simulated): at most one map message per period
UNKNOWN = 255
_Q = 16.0  # log-odds quantisation steps per unit for the look-up table

# uint8 index = clip(round(L * _Q) + 128) -> occupancy percent; 128 (|L| < 1/32) = unknown
_LUT = np.round(100.0 / (1.0 + np.exp(-(np.arange(256) - 128) / _Q))).astype(np.uint8)
_LUT[128] = UNKNOWN


def encode_grid(log_odds: NDArray[np.float32]) -> bytes:
    """uint8 occupancy (row-major) of a log-odds array, zlib-compressed (level 1)."""
    q = np.empty(log_odds.shape, dtype=np.float32)
    np.multiply(log_odds, _Q, out=q)
    np.add(q, 128.5, out=q)
    np.clip(q, 0.0, 255.0, out=q)
    cells = _LUT[q.astype(np.uint8)]
    return zlib.compress(cells.tobytes(), 1)


def decode_grid(msg: MapMsg) -> NDArray[np.uint8]:
    """The (height, width) uint8 grid of a ``MapMsg`` (clients, tests)."""
    raw = zlib.decompress(base64.b64decode(msg.data))
    return np.frombuffer(raw, dtype=np.uint8).reshape(msg.height, msg.width)


def _box(g: OccupancyGrid, ref: OccupancyGrid) -> tuple[int, int, int, int] | None:
    """``g.touched`` in ``ref``'s cell indices (the two windows may have scrolled apart)."""
    t = g.touched
    if t is None:
        return None
    c = ref.cfg.cell
    di, dj = round((g.y0 - ref.y0) / c), round((g.x0 - ref.x0) / c)
    return (t[0] + di, t[1] + dj, t[2] + di, t[3] + dj)


def merged_crop(
    grid: OccupancyGrid, map_grid: OccupancyGrid | None
) -> tuple[NDArray[np.float32], float, float] | None:
    """(log-odds crop, origin x, origin y) over what either grid touched, in ``grid``'s cells,
    the map's occupied cells over the sonar grid's; None if nothing was written yet."""
    boxes = [b for b in (_box(grid, grid), _box(map_grid, grid) if map_grid else None) if b]
    if not boxes:
        return None
    n = grid.n
    i0 = max(0, min(b[0] for b in boxes))
    j0 = max(0, min(b[1] for b in boxes))
    i1 = min(n, max(b[2] for b in boxes))
    j1 = min(n, max(b[3] for b in boxes))
    if i0 >= i1 or j0 >= j1:
        return None
    out = grid.log_odds[i0:i1, j0:j1]
    if map_grid is not None:
        c = grid.cfg.cell
        di, dj = round((map_grid.y0 - grid.y0) / c), round((map_grid.x0 - grid.x0) / c)
        # the crop's rows/cols in map_grid's indices, clipped to its window
        mi0, mi1 = max(i0 - di, 0), min(i1 - di, map_grid.n)
        mj0, mj1 = max(j0 - dj, 0), min(j1 - dj, map_grid.n)
        if mi0 < mi1 and mj0 < mj1:
            out = out.copy()
            m = map_grid.log_odds[mi0:mi1, mj0:mj1]
            o = out[mi0 + di - i0 : mi1 + di - i0, mj0 + dj - j0 : mj1 + dj - j0]
            np.copyto(o, np.maximum(o, m), where=m > 0.0)
    c = grid.cfg.cell
    return out, grid.x0 + j0 * c, grid.y0 + i0 * c


class MapTelemetry:
    """Builds and publishes ``map``/``path`` for a planned navigator (see module doc)."""

    def __init__(self, frame: str, period: float = MAP_PERIOD) -> None:
        self.frame = frame  # "map" with a given map, else "odom"
        self.period = period
        self._map_t = -math.inf
        self._map_key: tuple[Any, ...] | None = None
        self._map_bytes: bytes | None = None
        self._path_key: tuple[Any, ...] | None = None
        self.maps_sent = 0
        self.paths_sent = 0

    # --- map --------------------------------------------------------------------------------
    def map_msg(self, nav: PlannedNavigator, now: float) -> MapMsg | None:
        """The grid message if one is due and something changed, else None."""
        if now - self._map_t < self.period:
            return None
        grid, mg = nav.grid, nav.map_grid
        if grid is None:
            return None
        key = (
            id(grid),
            grid.version,
            grid.x0,
            grid.y0,
            mg.version if mg else None,
            mg.x0 if mg else None,
        )
        if key == self._map_key:
            return None
        self._map_key = key
        crop = merged_crop(grid, mg)
        if crop is None:
            return None
        lo, x0, y0 = crop
        blob = encode_grid(lo)
        self._map_t = now
        if blob == self._map_bytes:
            return None
        self._map_bytes = blob
        h, w = lo.shape
        return MapMsg(
            t=now,
            frame="map" if self.frame == "map" else "odom",
            origin_x=x0,
            origin_y=y0,
            resolution=grid.cfg.cell,
            width=w,
            height=h,
            data=base64.b64encode(blob).decode("ascii"),
            source="map+sonar" if mg is not None else "sonar",
        )

    # --- path -------------------------------------------------------------------------------
    def path_msg(
        self, now: float, diag: Any, goal_id: str | None, goal: tuple[float, float] | None
    ) -> PathMsg | None:
        """The path message when the path, the waypoint's presence or the goal changed."""
        if isinstance(diag, PlannedDiagnostics) and goal_id is not None:
            pts = tuple(diag.path)
            wp: tuple[float, float] | None = (float(diag.waypoint[0]), float(diag.waypoint[1]))
        else:
            pts, wp = (), None
        key = (goal_id, pts, wp is None)
        if key == self._path_key:
            return None
        self._path_key = key
        return PathMsg(
            t=now,
            frame="map" if self.frame == "map" else "odom",
            goal_id=goal_id,
            goal=[goal[0], goal[1]] if goal is not None and goal_id is not None else None,
            points=[[float(p[0]), float(p[1])] for p in pts],
            waypoint=list(wp) if wp is not None else None,
        )

    def publish(self, api: Any, now: float, navigator: Any, diag: Any, goal: Any) -> None:
        """Publish what is due (``api.publish(key, msg)``); a paper navigator publishes none."""
        if not isinstance(navigator, PlannedNavigator):
            return
        gid, gxy = (goal.id, (goal.x, goal.y)) if goal is not None else (None, None)
        pm = self.path_msg(now, diag, gid, gxy)
        if pm is not None:
            api.publish("path", pm)
            self.paths_sent += 1
        mm = self.map_msg(navigator, now)
        if mm is not None:
            api.publish("map", mm)
            self.maps_sent += 1


def fill_localisation(msg: Nav, navigator: Any, diag: Any = None) -> Nav:
    """``Nav.localizer``, and with MCL the pose and covariance also between goals; with a
    goal and a planned path (``diag``), ``Nav.path_remaining``."""
    if not isinstance(navigator, PlannedNavigator):
        return msg
    if isinstance(diag, PlannedDiagnostics) and diag.path and msg.goal and msg.pose:
        msg.path_remaining = remaining_length(diag.path, (msg.pose[0], msg.pose[1]))
    mcl = navigator.mcl
    msg.localizer = "mcl" if mcl is not None else "odometry"
    if msg.pose is None and mcl is not None and mcl.n > 0:
        pose, cov = mcl.estimate()
        msg.pose = [float(pose[0]), float(pose[1]), float(pose[2])]
        msg.pose_cov = [[float(v) for v in row] for row in cov]
        msg.pose_sigma = position_sigma(cov)
    return msg


__all__ = ["MAP_PERIOD", "MapTelemetry", "decode_grid", "encode_grid", "fill_localisation"]
