"""Online log-odds occupancy grid from the sonar ring (docs/planning.md).

The inverse sensor model is the beam model in use (``control.sonar_beam``): a reading is the
first echo inside the lobe, so every ray of the lobe (``BeamModel.offsets``; one ray for ``ray``)
is free up to the range and the arc at the range is occupied somewhere; nothing is learnt past
it. A reading at the sensor's maximum range (no echo) only clears, and only up to
``clear_limit``, since a missing echo may be a specular wall (Polaroid) or a dropout. Under the
Polaroid model a smooth wall past 15 deg incidence gives no echo, so a lobe sweeping over it
says little: its free update is scaled down (``free_scale``) and a cell already occupied is
cleared at a quarter rate (``protect``), so walls seen at normal incidence stay.

The grid lives in the navigator's frame (its pose estimate), 5 cm cells, and its memory is
bounded: a square window of ``size`` metres (default 50 m: 1000 x 1000 cells, float32 log-odds
+ an int32 stamp = 8 MB)
that scrolls to keep the robot ``margin`` metres from its edges; what leaves the window is
forgotten. Pure numpy, no clocks.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .perception import SonarPoseLike
from .sonar_beam import BeamModel, beam_model

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Pose = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class GridConfig:
    cell: float = 0.05  # m
    size: float = 50.0  # m, side of the square window (memory cap: (size / cell)^2 float32)
    margin: float = 5.0  # m, the window scrolls when the robot comes this close to an edge
    l_free: float = -0.35  # log-odds per free observation
    l_occ: float = 0.9  # ... per occupied observation (arc cells)
    l_min: float = -2.5
    l_max: float = 3.5
    occupied: float = 0.6  # log-odds above this count as occupied (p ~ 0.65)
    free: float = -0.6  # ... below this as free
    clear_limit: float | None = None  # m, a no-echo reading clears only this far (None: model)
    free_scale: float | None = None  # x l_free for the lobe's free cells (None: per model)
    arc_full: float = 0.3  # m, arcs up to this long give each cell the full l_occ
    protect: float | None = None  # x the free update of a cell already occupied (None: per
    # model; polaroid: walls seen at normal incidence are not erased by oblique lobes)
    max_range: float = 5.0  # m, readings >= max_range - 0.05 carry no echo
    min_range: float = 0.05  # m, shorter readings are ignored (ring noise)
    free_rays: int = 5  # lobe rays traced for free space (the arc uses all the model's rays)


# Per model (free_scale, clear_limit, protect): the Polaroid lobe loses echoes of walls beyond
# 15 deg incidence, so its free space is weaker evidence (and weaker still on a cell already
# occupied), and a missing echo is mostly a specular wall.
_MODEL_FREE: dict[str, tuple[float, float, float]] = {
    "cone": (1.0, 2.0, 1.0),
    "ray": (1.0, 2.0, 1.0),
    "polaroid": (0.4, 0.5, 0.25),
}


class OccupancyGrid:
    """Log-odds grid ``L`` (rows = y, columns = x); cell (i, j) covers
    x in [x0 + j cell, x0 + (j + 1) cell), y likewise from ``y0``."""

    def __init__(
        self,
        sonar_poses: Sequence[SonarPoseLike],
        model: str | BeamModel = "cone",
        cfg: GridConfig | None = None,
        centre: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        self.cfg = c = cfg or GridConfig()
        self.beam = model if isinstance(model, BeamModel) else beam_model(model)
        self.n = round(c.size / c.cell)
        self.log_odds = np.zeros((self.n, self.n), dtype=np.float32)
        self._stamp = np.zeros(self.n * self.n, dtype=np.int32)  # last sweep marking a cell hit
        self._inside: NDArray[np.bool_] = np.zeros(0, dtype=bool)  # of the last _flat call
        self.version = 0  # bumped by every update (planners compare)
        self.touched: tuple[int, int, int, int] | None = None  # rows/cols (i0, j0, i1, j1)
        self._sx = np.array([p.x for p in sonar_poses])
        self._sy = np.array([p.y for p in sonar_poses])
        self._sh = np.array([p.heading for p in sonar_poses])
        self._place(centre)
        fs, cl, pr = _MODEL_FREE.get(self.beam.name, (1.0, 2.0, 1.0))
        self.free_scale = fs if c.free_scale is None else c.free_scale
        self.clear_limit = cl if c.clear_limit is None else c.clear_limit
        self.protect = pr if c.protect is None else c.protect
        # free space is traced along at most free_rays rays of the lobe (its edges and axis
        # kept), one sample per cell length (a diagonal may skip a corner cell; the next sweep,
        # 3 cm on, fills it)
        off = self.beam.offsets
        if off.shape[0] > c.free_rays:
            off = off[np.round(np.linspace(0, off.shape[0] - 1, c.free_rays)).astype(int)]
        self._free_off = off
        self._steps = np.arange(0.0, c.max_range + c.cell, c.cell)

    # ------------------------------------------------------------------ geometry
    def _place(self, centre: tuple[float, float]) -> None:
        half = 0.5 * self.n * self.cfg.cell
        c = self.cfg.cell
        self.x0 = math.floor((centre[0] - half) / c) * c
        self.y0 = math.floor((centre[1] - half) / c) * c

    @property
    def nbytes(self) -> int:
        return int(self.log_odds.nbytes)

    def index(self, x: FloatArray, y: FloatArray) -> tuple[IntArray, IntArray]:
        """(row, col) of world points (may be outside the window)."""
        c = self.cfg.cell
        return (
            np.floor((np.asarray(y) - self.y0) / c).astype(np.int64),
            np.floor((np.asarray(x) - self.x0) / c).astype(np.int64),
        )

    def centre_of(self, row: IntArray, col: IntArray) -> tuple[FloatArray, FloatArray]:
        c = self.cfg.cell
        x: FloatArray = self.x0 + (np.asarray(col, dtype=np.float64) + 0.5) * c
        y: FloatArray = self.y0 + (np.asarray(row, dtype=np.float64) + 0.5) * c
        return x, y

    def value_at(self, x: float, y: float) -> float:
        r, col = self.index(np.array([x]), np.array([y]))
        if 0 <= r[0] < self.n and 0 <= col[0] < self.n:
            return float(self.log_odds[r[0], col[0]])
        return 0.0

    def scroll_to(self, x: float, y: float) -> bool:
        """Keep (x, y) at least ``margin`` from the edges: re-centre the window on it, keeping
        the overlap and forgetting the rest. True if the window moved."""
        c = self.cfg
        lo_x, lo_y = self.x0 + c.margin, self.y0 + c.margin
        hi_x, hi_y = self.x0 + self.n * c.cell - c.margin, self.y0 + self.n * c.cell - c.margin
        if lo_x <= x <= hi_x and lo_y <= y <= hi_y:
            return False
        ox, oy = self.x0, self.y0
        self._place((x, y))
        dj = round((self.x0 - ox) / c.cell)
        di = round((self.y0 - oy) / c.cell)
        new = np.zeros_like(self.log_odds)
        n = self.n
        si, sj = slice(max(di, 0), n + min(di, 0)), slice(max(dj, 0), n + min(dj, 0))
        ti, tj = slice(max(-di, 0), n + min(-di, 0)), slice(max(-dj, 0), n + min(-dj, 0))
        new[ti, tj] = self.log_odds[si, sj]
        self.log_odds = new
        if self.touched is not None:
            i0, j0, i1, j1 = self.touched
            i0, i1 = max(i0 - di, 0), min(i1 - di, n)
            j0, j1 = max(j0 - dj, 0), min(j1 - dj, n)
            self.touched = (i0, j0, i1, j1) if i0 < i1 and j0 < j1 else None
        self.version += 1
        return True

    # ------------------------------------------------------------------ sensor model
    def update(self, pose: Pose, ranges: Sequence[float] | FloatArray) -> None:
        """Fold one sweep taken at ``pose`` (navigator frame) into the grid."""
        c = self.cfg
        x, y, th = pose
        self.scroll_to(x, y)
        r = np.asarray(ranges, dtype=np.float64)
        ok = r >= c.min_range
        if not ok.any():
            return
        echo = r < c.max_range - 0.05
        ct, st = math.cos(th), math.sin(th)
        ox = x + ct * self._sx - st * self._sy
        oy = y + st * self._sx + ct * self._sy
        reach = np.where(echo, r, self.clear_limit)  # free up to here (exclusive near an echo)
        base = th + self._sh
        ang = base[:, None] + self.beam.offsets[None, :]  # (s, k): every ray of the lobe
        ca, sa = np.cos(ang), np.sin(ang)
        # free samples: d < reach - half a cell, along the lobe's (thinned) rays
        fang = base[:, None] + self._free_off[None, :]
        d = self._steps[None, None, :]
        lim = (reach - 0.5 * c.cell)[:, None, None]
        mask = (d < lim) & ok[:, None, None]
        fx = ox[:, None, None] + np.cos(fang)[:, :, None] * d
        fy = oy[:, None, None] + np.sin(fang)[:, :, None] * d
        mask = np.broadcast_to(mask, fx.shape)
        free = self._flat(fx[mask], fy[mask])
        # occupied: the arc at the range (every ray's end point)
        hit = ok & echo
        flat = self.log_odds.reshape(-1)
        self.version += 1
        if hit.any():
            ex = ox[hit, None] + ca[hit] * r[hit, None]
            ey = oy[hit, None] + sa[hit] * r[hit, None]
            occ = self._flat(ex.ravel(), ey.ravel())
            # a cell on an arc is not also cleared in this sweep (fancy-index updates apply
            # once per distinct cell, duplicates need no unique())
            self._stamp[occ] = self.version
            free = free[self._stamp[free] != self.version]
            # the echo lies somewhere on the arc: a wide arc's cells get less evidence each
            # (l_occ for an arc up to arc_full long), so views from elsewhere decide
            arc = 2.0 * self.beam.half_angle * r[hit]
            w = np.minimum(1.0, c.arc_full / np.maximum(arc, 1e-9))
            wk = np.repeat(w, self.beam.rays)[self._inside]
            flat[occ] = np.minimum(flat[occ] + c.l_occ * wk, c.l_max)
        if free.size:
            cur = flat[free]
            step = c.l_free * self.free_scale * np.where(cur > c.occupied, self.protect, 1.0)
            flat[free] = np.maximum(cur + step, c.l_min)

    def _flat(self, x: FloatArray, y: FloatArray) -> IntArray:
        """Flat indices of the points inside the window (others dropped); grows ``touched``."""
        i, j = self.index(x, y)
        inside = (i >= 0) & (i < self.n) & (j >= 0) & (j < self.n)
        self._inside = inside
        if inside.any():
            ii, jj = i[inside], j[inside]
            box = (int(ii.min()), int(jj.min()), int(ii.max()) + 1, int(jj.max()) + 1)
            t = self.touched
            if t is not None:
                box = (min(t[0], box[0]), min(t[1], box[1]), max(t[2], box[2]), max(t[3], box[3]))
            self.touched = box
        out: IntArray = i[inside] * self.n + j[inside]
        return out

    # ------------------------------------------------------------------ views
    def occupied_mask(self) -> NDArray[np.bool_]:
        return self.log_odds > self.cfg.occupied

    def known_mask(self) -> NDArray[np.bool_]:
        return (self.log_odds > self.cfg.occupied) | (self.log_odds < self.cfg.free)

    def add_segments(self, segments: FloatArray, value: float | None = None) -> None:
        """Paint line segments (N, 4) as occupied (a given map); samples every half cell."""
        seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
        if seg.size == 0:
            return
        v = self.cfg.l_max if value is None else value
        length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
        k = np.maximum(np.ceil(length / (0.5 * self.cfg.cell)).astype(np.int64), 1)
        t = np.concatenate([np.linspace(0.0, 1.0, n + 1) for n in k])
        rep = np.repeat(np.arange(seg.shape[0]), k + 1)
        px = seg[rep, 0] + t * (seg[rep, 2] - seg[rep, 0])
        py = seg[rep, 1] + t * (seg[rep, 3] - seg[rep, 1])
        self.log_odds.reshape(-1)[self._flat(px, py)] = v
        self.version += 1


__all__ = ["GridConfig", "OccupancyGrid"]
