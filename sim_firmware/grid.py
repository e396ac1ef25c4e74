"""Uniform-grid spatial index over line segments, with vectorised DDA traversal.

Each cell lists (CSR layout) the segments whose supercover passes through it; a ray gathers the
segments of the cells it crosses (Amanatides & Woo style DDA, all rays at once in numpy).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# Crossings this close after the end of a ray/segment still count: keeps the index conservative
# for end points lying exactly on a cell boundary (extra candidates are harmless).
_T_EPS = 1e-7
_MAX_CELLS = 4_000_000
_BUILD_CHUNK = 2048


def auto_cell_size(segments: FloatArray) -> float:
    """Cell edge giving a few segments per cell: ~sqrt(area / (2 N)), bounded to sane values."""
    xs = segments[:, 0::2]
    ys = segments[:, 1::2]
    w = float(xs.max() - xs.min())
    h = float(ys.max() - ys.min())
    extent = max(w, h, 1e-3)
    area = max(w, 1e-3 * extent) * max(h, 1e-3 * extent)
    c = math.sqrt(area / (2.0 * len(segments)))
    c = max(c, math.sqrt(area / _MAX_CELLS), 1e-3 * extent)
    return min(c, extent)


class SegmentGrid:
    """Static grid index; `candidates` for rays, `in_box` for proximity queries."""

    def __init__(self, segments: FloatArray, cell_size: float | None = None) -> None:
        seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
        if seg.shape[0] == 0:
            raise ValueError("SegmentGrid needs at least one segment")
        c = float(cell_size) if cell_size is not None else auto_cell_size(seg)
        if not (c > 0.0 and math.isfinite(c)):
            raise ValueError(f"cell_size must be a positive finite number, got {cell_size!r}")
        xs = seg[:, 0::2]
        ys = seg[:, 1::2]
        pad = 1e-6 * max(1.0, float(np.abs(seg).max()))
        self.x0 = float(xs.min()) - pad
        self.y0 = float(ys.min()) - pad
        self.nx = max(1, math.ceil((float(xs.max()) + pad - self.x0) / c))
        self.ny = max(1, math.ceil((float(ys.max()) + pad - self.y0) / c))
        if self.nx * self.ny > _MAX_CELLS:
            raise ValueError(f"cell_size {c} gives {self.nx}x{self.ny} cells (> {_MAX_CELLS})")
        self.cell = c
        self.x1 = self.x0 + self.nx * c
        self.y1 = self.y0 + self.ny * c
        self._build(seg)

    def _build(self, seg: FloatArray) -> None:
        ex = seg[:, 2] - seg[:, 0]
        ey = seg[:, 3] - seg[:, 1]
        length = np.hypot(ex, ey)
        order = np.argsort(length)  # similar lengths per chunk keep the DDA arrays small
        seg_parts: list[IntArray] = []
        cell_parts: list[IntArray] = []
        for lo in range(0, len(order), _BUILD_CHUNK):
            idx = order[lo : lo + _BUILD_CHUNK]
            rows, cells = self.traverse(
                seg[idx, 0], seg[idx, 1], ex[idx] / length[idx], ey[idx] / length[idx], length[idx]
            )
            seg_parts.append(idx[rows])
            cell_parts.append(cells)
        seg_ids = np.concatenate(seg_parts)
        cell_ids = np.concatenate(cell_parts)
        # Drop duplicate (cell, segment) pairs, then CSR by cell.
        key = np.unique(cell_ids * len(seg) + seg_ids)
        cell_sorted = key // len(seg)
        self.items: IntArray = (key % len(seg)).astype(np.int64)
        counts = np.bincount(cell_sorted, minlength=self.nx * self.ny)
        self.count: IntArray = counts.astype(np.int64)
        self.start: IntArray = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)

    # ------------------------------------------------------------------ traversal
    def traverse(
        self,
        ox: FloatArray,
        oy: FloatArray,
        dx: FloatArray,
        dy: FloatArray,
        t_max: FloatArray | float,
    ) -> tuple[IntArray, IntArray]:
        """Cells crossed by rays o + t d, 0 <= t <= t_max (d unit): (row, cell id), row-grouped.

        Cells of a row come in traversal order. Cell id = iy * nx + ix.
        """
        m = ox.shape[0]
        c = self.cell
        t_hi = np.broadcast_to(np.asarray(t_max, dtype=np.float64), (m,))
        zx = dx == 0.0
        zy = dy == 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            inv_x = np.where(zx, 0.0, 1.0 / np.where(zx, 1.0, dx))
            inv_y = np.where(zy, 0.0, 1.0 / np.where(zy, 1.0, dy))
            # Slab clip against the grid rectangle.
            ax_ = (self.x0 - ox) * inv_x
            bx_ = (self.x1 - ox) * inv_x
            ay_ = (self.y0 - oy) * inv_y
            by_ = (self.y1 - oy) * inv_y
        in_x = (ox >= self.x0) & (ox <= self.x1)
        in_y = (oy >= self.y0) & (oy <= self.y1)
        lo_x = np.where(zx, np.where(in_x, -np.inf, np.inf), np.minimum(ax_, bx_))
        hi_x = np.where(zx, np.where(in_x, np.inf, -np.inf), np.maximum(ax_, bx_))
        lo_y = np.where(zy, np.where(in_y, -np.inf, np.inf), np.minimum(ay_, by_))
        hi_y = np.where(zy, np.where(in_y, np.inf, -np.inf), np.maximum(ay_, by_))
        t0 = np.maximum(np.maximum(lo_x, lo_y), 0.0)
        t1 = np.minimum(np.minimum(hi_x, hi_y), t_hi)
        valid = t0 <= t1 + _T_EPS
        if not np.any(valid):
            return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)
        t0 = np.where(valid, t0, 0.0)
        t1 = np.where(valid, t1, 0.0)
        ix0 = np.clip(np.floor((ox + t0 * dx - self.x0) / c), 0, self.nx - 1).astype(np.int64)
        iy0 = np.clip(np.floor((oy + t0 * dy - self.y0) / c), 0, self.ny - 1).astype(np.int64)
        sx = np.where(dx < 0.0, -1, 1).astype(np.int64)
        sy = np.where(dy < 0.0, -1, 1).astype(np.int64)
        span = float(np.max(t1 - t0)) if m else 0.0
        k_max = max(1, math.ceil(span / c) + 2)
        k = np.arange(k_max, dtype=np.int64)[None, :]
        # Boundary crossed by the k-th x step: x0 + (ix0 + [sx > 0] + sx * k) * c.
        bx = self.x0 + (ix0[:, None] + (sx[:, None] > 0) + sx[:, None] * k) * c
        by = self.y0 + (iy0[:, None] + (sy[:, None] > 0) + sy[:, None] * k) * c
        tx = np.where(zx[:, None], np.inf, (bx - ox[:, None]) * inv_x[:, None])
        ty = np.where(zy[:, None], np.inf, (by - oy[:, None]) * inv_y[:, None])
        t_all = np.concatenate((tx, ty), axis=1)
        order = np.argsort(t_all, axis=1, kind="stable")
        t_sorted = np.take_along_axis(t_all, order, axis=1)
        is_x = order < k_max
        ix = ix0[:, None] + sx[:, None] * np.cumsum(is_x, axis=1)
        iy = iy0[:, None] + sy[:, None] * np.cumsum(~is_x, axis=1)
        ix = np.concatenate((ix0[:, None], ix), axis=1)
        iy = np.concatenate((iy0[:, None], iy), axis=1)
        enter = np.concatenate((t0[:, None], t_sorted), axis=1)
        keep = (
            (enter <= t1[:, None] + _T_EPS)
            & valid[:, None]
            & (ix >= 0)
            & (ix < self.nx)
            & (iy >= 0)
            & (iy < self.ny)
        )
        rows = np.broadcast_to(np.arange(m, dtype=np.int64)[:, None], keep.shape)[keep]
        return rows, (iy * self.nx + ix)[keep]

    # ------------------------------------------------------------------ queries
    def candidates(
        self, ox: FloatArray, oy: FloatArray, dx: FloatArray, dy: FloatArray, max_range: float
    ) -> tuple[IntArray, IntArray]:
        """(ray index, segment index) pairs to test, grouped by ray (duplicates possible)."""
        rows, cells = self.traverse(ox, oy, dx, dy, max_range)
        counts = self.count[cells]
        total = int(counts.sum())
        if total == 0:
            return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)
        ray_ids = np.repeat(rows, counts)
        first = np.cumsum(counts) - counts
        pos = np.arange(total, dtype=np.int64) + np.repeat(self.start[cells] - first, counts)
        return ray_ids, self.items[pos]

    def in_box(self, x0: float, y0: float, x1: float, y1: float) -> IntArray:
        """Unique indices of segments listed in cells overlapping [x0, x1] x [y0, y1]."""
        c = self.cell
        i0 = max(0, math.floor((x0 - self.x0) / c))
        i1 = min(self.nx - 1, math.floor((x1 - self.x0) / c))
        j0 = max(0, math.floor((y0 - self.y0) / c))
        j1 = min(self.ny - 1, math.floor((y1 - self.y0) / c))
        if i0 > i1 or j0 > j1:
            return np.empty(0, dtype=np.int64)
        if i0 == i1 and j0 == j1:
            cell = j0 * self.nx + i0
            return self.items[self.start[cell] : self.start[cell + 1]]
        parts = [
            self.items[self.start[j * self.nx + i0] : self.start[j * self.nx + i1 + 1]]
            for j in range(j0, j1 + 1)
        ]
        return np.unique(np.concatenate(parts))
