"""Sonar Monte Carlo localisation against a given map (docs/planning.md, "MCL").

A particle filter in the map frame, in the manner of SONARNL / AMCL:

* **motion**: each odometry increment is split into rotation, translation, rotation and
  perturbed with noise proportional to them (``alpha``; Thrun, Burgard, Fox, *Probabilistic
  Robotics*, sample_motion_model_odometry);
* **sonar likelihood** from the beam model in use (``control.sonar_beam``): a reading ``r`` of
  disc ``i`` says the first echo lies on the lobe's arc at ``r``: the arc's rays (the model's
  ``offsets``; one ray for ``ray``) end at ``r`` and the one nearest a map wall counts, scored
  on a *likelihood field* (distance to the nearest wall, precomputed on the map raster) with
  the model's range sigma plus a map/beam mismatch term, mixed with a uniform part; readings at
  maximum range (no echo: specular loss, dropouts, open space) carry no evidence;
* **updates** only after ``update_dist`` / ``update_angle`` of motion (and the first step);
* **adaptive resampling**: only when the effective sample size falls below ``resample_neff``
  of the particle count, low-variance; the count adapts by KLD sampling (Fox 2003) between
  ``n_min`` and ``n_max``; a few random particles around the estimate are injected when the
  average likelihood drops (augmented MCL's w_slow/w_fast), for recovery.

The estimate is the weighted mean (circular for theta) and its covariance. The likelihood
field costs one raster of the map's bounding box (5 cm, float32: 20 m x 20 m = 0.64 MB) and is
built from the segments directly (point-to-segment distances, chunked numpy).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from protocol.angles import wrap_angle

from .perception import SonarPoseLike
from .sonar_beam import BeamModel, beam_model

FloatArray = NDArray[np.float64]
Pose = tuple[float, float, float]
Cov3 = tuple[tuple[float, float, float], ...]


@dataclass(frozen=True, slots=True)
class MclConfig:
    n_max: int = 2000  # the start: a 1 m / 20 deg error must hold particles near the truth
    n_min: int = 150
    init_sigma: tuple[float, float, float] = (0.6, 0.6, math.radians(15.0))  # m, m, rad
    alpha: tuple[float, float, float, float] = (0.05, 0.02, 0.08, 0.02)  # rr, rt, tt, tr
    update_dist: float = 0.1  # m
    update_angle: float = math.radians(6.0)
    max_rays: int = 5  # lobe rays scored per disc (the model's, evenly thinned to this)
    field_cell: float = 0.05  # m
    field_max: float = 1.0  # m, the likelihood field is clipped here
    sigma_map: float = 0.1  # m, map / beam mismatch added to the model's range sigma
    z_hit: float = 0.8
    z_rand: float = 0.2
    max_range: float = 5.0  # m, readings >= max_range - 0.05 carry no echo
    min_range: float = 0.1
    temper: float = 0.5  # exponent on the product of the discs' likelihoods (correlated)
    resample_neff: float = 0.5
    kld_bin: tuple[float, float, float] = (0.2, 0.2, math.radians(10.0))
    kld_eps: float = 0.05
    kld_z: float = 2.33  # upper 1 - 0.01 quantile
    alpha_slow: float = 0.002
    alpha_fast: float = 0.1
    inject_sigma: tuple[float, float, float] = (0.5, 0.5, math.radians(15.0))


def _segment_distance(px: FloatArray, py: FloatArray, seg: FloatArray, cap: float) -> FloatArray:
    """Distance of each point to the nearest segment, capped; chunked over the points."""
    out = np.full(px.shape[0], cap)
    if seg.shape[0] == 0:
        return out
    ax, ay = seg[:, 0], seg[:, 1]
    ex, ey = seg[:, 2] - ax, seg[:, 3] - ay
    l2 = np.maximum(ex * ex + ey * ey, 1e-12)
    chunk = max(1, 250_000 // seg.shape[0])  # (points x segments) temporaries: 2 MB each
    for s in range(0, px.shape[0], chunk):
        x = px[s : s + chunk, None]
        y = py[s : s + chunk, None]
        u = np.clip(((x - ax) * ex + (y - ay) * ey) / l2, 0.0, 1.0)
        d = np.hypot(ax + u * ex - x, ay + u * ey - y).min(axis=1)
        out[s : s + chunk] = np.minimum(d, cap)
    return out


class LikelihoodField:
    """Distance (m, capped at ``cap``) from each 5 cm cell to the nearest map wall/point."""

    def __init__(
        self,
        segments: FloatArray,
        points: FloatArray | None = None,
        cell: float = 0.05,
        cap: float = 1.0,
        pad: float = 1.0,
    ) -> None:
        seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
        pts = np.zeros((0, 2)) if points is None else np.asarray(points, float).reshape(-1, 2)
        allx = np.r_[seg[:, 0], seg[:, 2], pts[:, 0]]
        ally = np.r_[seg[:, 1], seg[:, 3], pts[:, 1]]
        if allx.size == 0:
            raise ValueError("MCL needs a map with walls or points")
        self.cell, self.cap = cell, cap
        self.x0 = math.floor((allx.min() - pad) / cell) * cell
        self.y0 = math.floor((ally.min() - pad) / cell) * cell
        self.w = math.ceil((allx.max() + pad - self.x0) / cell)
        self.h = math.ceil((ally.max() + pad - self.y0) / cell)
        segs = seg
        if pts.size:  # scan points as zero-length segments
            segs = np.r_[seg, np.c_[pts, pts]]
        cx = self.x0 + (np.arange(self.w) + 0.5) * cell
        self.dist = np.empty((self.h, self.w), dtype=np.float32)
        lo_y = np.minimum(segs[:, 1], segs[:, 3])
        hi_y = np.maximum(segs[:, 1], segs[:, 3])
        rows = max(1, 20_000 // self.w)
        for i0 in range(0, self.h, rows):  # row blocks: bounded temporaries, and only the
            i1 = min(i0 + rows, self.h)  # segments within cap of the block count
            cy = self.y0 + (np.arange(i0, i1) + 0.5) * cell
            near = (hi_y >= cy[0] - cap) & (lo_y <= cy[-1] + cap)
            px = np.tile(cx, i1 - i0)
            py = np.repeat(cy, self.w)
            d = _segment_distance(px, py, segs[near], cap)
            self.dist[i0:i1] = d.reshape(i1 - i0, self.w)
        self.segments = seg

    def lookup(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Field values at points; ``cap`` outside the raster."""
        j = np.floor((x - self.x0) / self.cell).astype(np.int64)
        i = np.floor((y - self.y0) / self.cell).astype(np.int64)
        ok = (i >= 0) & (i < self.h) & (j >= 0) & (j < self.w)
        out = np.full(x.shape, self.cap, dtype=np.float64)
        out[ok] = self.dist[i[ok], j[ok]]
        return out


def _wrap(a: FloatArray) -> FloatArray:
    return np.remainder(a + math.pi, 2.0 * math.pi) - math.pi


class SonarMCL:
    """Monte Carlo localisation on a map's likelihood field; ``pose`` / ``covariance``."""

    def __init__(
        self,
        field: LikelihoodField,
        sonar_poses: Sequence[SonarPoseLike],
        model: str | BeamModel = "cone",
        cfg: MclConfig | None = None,
        *,
        seed: int = 0,
    ) -> None:
        self.cfg = cfg or MclConfig()
        self.field = field
        self.beam = model if isinstance(model, BeamModel) else beam_model(model)
        self._sx = np.array([p.x for p in sonar_poses])
        self._sy = np.array([p.y for p in sonar_poses])
        self._sh = np.array([p.heading for p in sonar_poses])
        off = self.beam.offsets
        if off.shape[0] > self.cfg.max_rays:  # keep the edges and the axis, thin the rest
            off = off[np.round(np.linspace(0, off.shape[0] - 1, self.cfg.max_rays)).astype(int)]
        self._offsets = off
        self._seed = seed
        self.rng = np.random.default_rng(seed)
        self.p = np.zeros((0, 3))
        self.wts = np.zeros(0)
        self._odom: Pose | None = None
        self._moved = (0.0, 0.0)
        self._first = True
        self._version = 0
        self._cache: tuple[tuple[int, int], Pose, Cov3] | None = None
        self.updates = 0
        self.resamples = 0
        self._w_slow = self._w_fast = 0.0

    def init(self, pose: Pose, sigma: tuple[float, float, float] | None = None) -> None:
        """Particles around ``pose`` (map frame) with ``sigma`` (default ``init_sigma``)."""
        cfg = self.cfg
        s = np.asarray(sigma or cfg.init_sigma)
        self.rng = np.random.default_rng(self._seed)
        self.p = np.asarray(pose, dtype=np.float64) + self.rng.standard_normal((cfg.n_max, 3)) * s
        self.p[:, 2] = _wrap(self.p[:, 2])
        self.wts = np.full(cfg.n_max, 1.0 / cfg.n_max)
        self._version += 1
        self._odom = None
        self._moved = (0.0, 0.0)
        self._first = True
        self._w_slow = self._w_fast = 0.0

    @property
    def n(self) -> int:
        return int(self.p.shape[0])

    # ------------------------------------------------------------------ motion
    def predict(self, odom: Pose) -> None:
        """Move the particles by the odometry increment since the last call."""
        if self._odom is None:
            self._odom = odom
            return
        x0, y0, t0 = self._odom
        dx, dy = odom[0] - x0, odom[1] - y0
        dth = wrap_angle(odom[2] - t0)
        self._odom = odom
        trans = math.hypot(dx, dy)
        if trans < 1e-6 and abs(dth) < 1e-7:
            return
        rot1 = wrap_angle(math.atan2(dy, dx) - t0) if trans > 1e-3 else 0.0
        if abs(rot1) > math.pi / 2:  # driving backwards: a backward translation
            rot1 = wrap_angle(rot1 + math.pi)
            trans = -trans
        rot2 = wrap_angle(dth - rot1)
        a1, a2, a3, a4 = self.cfg.alpha
        n = self.n
        g = self.rng.standard_normal((n, 3))
        s1 = math.sqrt(a1 * rot1 * rot1 + a2 * trans * trans)
        st = math.sqrt(a3 * trans * trans + a4 * (rot1 * rot1 + rot2 * rot2))
        s2 = math.sqrt(a1 * rot2 * rot2 + a2 * trans * trans)
        r1 = rot1 + g[:, 0] * s1
        tr = trans + g[:, 1] * st
        r2 = rot2 + g[:, 2] * s2
        th = self.p[:, 2] + r1
        self.p[:, 0] += tr * np.cos(th)
        self.p[:, 1] += tr * np.sin(th)
        self.p[:, 2] = _wrap(th + r2)
        self._version += 1
        m0, m1 = self._moved
        self._moved = (m0 + abs(trans), m1 + abs(dth))

    # ------------------------------------------------------------------ sensing
    def log_likelihood(self, poses: FloatArray, ranges: FloatArray) -> FloatArray:
        """Tempered log-likelihood (n,) of a sweep at each pose (module docstring)."""
        cfg = self.cfg
        r = np.asarray(ranges, dtype=np.float64)
        use = (r >= cfg.min_range) & (r < cfg.max_range - 0.05)
        if not use.any():
            return np.zeros(poses.shape[0])
        r = r[use]
        sx, sy, sh = self._sx[use], self._sy[use], self._sh[use]
        x, y, th = poses[:, 0:1], poses[:, 1:2], poses[:, 2:3]
        c, s = np.cos(th), np.sin(th)
        ox = x + c * sx - s * sy  # (n, m)
        oy = y + s * sx + c * sy
        ang = (th + sh)[:, :, None] + self._offsets  # (n, m, k)
        ex = ox[:, :, None] + np.cos(ang) * r[None, :, None]
        ey = oy[:, :, None] + np.sin(ang) * r[None, :, None]
        d = self.field.lookup(ex, ey).min(axis=2)  # the arc's ray nearest a wall
        sig = np.sqrt(self.beam.range_sigma(r) ** 2 + cfg.sigma_map**2)
        p = cfg.z_hit * np.exp(-0.5 * (d / sig) ** 2) + cfg.z_rand * (
            sig * math.sqrt(2.0 * math.pi) / cfg.max_range
        )
        out: FloatArray = cfg.temper * np.log(p).sum(axis=1)
        return out

    def _used(self, ranges: Sequence[float] | FloatArray) -> int:
        r = np.asarray(ranges, dtype=np.float64)
        return int(((r >= self.cfg.min_range) & (r < self.cfg.max_range - 0.05)).sum())

    def update(self, odom: Pose, ranges: Sequence[float] | FloatArray) -> bool:
        """One control cycle: predict; weigh and maybe resample after enough motion. True if a
        measurement update ran."""
        cfg = self.cfg
        self.predict(odom)
        m_d, m_a = self._moved
        if not self._first and m_d < cfg.update_dist and m_a < cfg.update_angle:
            return False
        self._first = False
        self._moved = (0.0, 0.0)
        ll = self.log_likelihood(self.p, np.asarray(ranges, dtype=np.float64))
        top = float(ll.max())
        w = self.wts * np.exp(ll - top)
        total = float(w.sum())
        # per-disc likelihood (geometric mean over the discs used), averaged over the particles:
        # the injection rule's measure of how well the map explains the sweep
        m = max(1, self._used(ranges))
        w_avg = float(np.dot(self.wts, np.exp(ll / (cfg.temper * m))))
        if self._w_slow == 0.0:
            self._w_slow = self._w_fast = w_avg
        self._w_slow += cfg.alpha_slow * (w_avg - self._w_slow)
        self._w_fast += cfg.alpha_fast * (w_avg - self._w_fast)
        self.wts = w / total
        self._version += 1
        self.updates += 1
        neff = 1.0 / float(np.sum(self.wts**2))
        if neff < cfg.resample_neff * self.n:
            self._resample()
        return True

    def _resample(self) -> None:
        """Low-variance resampling with a KLD-sampled particle count, plus injection."""
        cfg = self.cfg
        n_draw = cfg.n_max
        u0 = self.rng.random() / n_draw
        cum = np.cumsum(self.wts)
        cum[-1] = 1.0
        idx = np.searchsorted(cum, u0 + np.arange(n_draw) / n_draw)
        self.rng.shuffle(idx)  # the KLD prefix must be a fair sample
        cand = self.p[idx]
        n = self._kld_count(cand)
        inject = 0.0
        if self._w_slow > 0.0:
            inject = max(0.0, 1.0 - self._w_fast / self._w_slow)
        k = min(int(inject * n), n // 4)
        new = cand[:n].copy()
        if k > 0:
            mean = np.asarray(self.pose)
            rnd = mean + self.rng.standard_normal((k, 3)) * np.asarray(cfg.inject_sigma)
            rnd[:, 2] = _wrap(rnd[:, 2])
            new[-k:] = rnd
        self.p = new
        self.wts = np.full(n, 1.0 / n)
        self._version += 1
        self.resamples += 1

    def _kld_count(self, cand: FloatArray) -> int:
        """Smallest prefix of ``cand`` satisfying the KLD bound for its occupied bins."""
        cfg = self.cfg
        b = np.floor(cand / np.asarray(cfg.kld_bin)).astype(np.int64)
        key = (b[:, 0] * 73856093) ^ (b[:, 1] * 19349663) ^ (b[:, 2] * 83492791)
        _, first = np.unique(key, return_index=True)
        new_bin = np.zeros(cand.shape[0], dtype=np.int64)
        new_bin[first] = 1
        k = np.cumsum(new_bin)  # bins among the first i+1 samples
        km1 = np.maximum(k - 1, 1).astype(np.float64)
        a = 2.0 / (9.0 * km1)
        need = km1 / (2.0 * cfg.kld_eps) * (1.0 - a + np.sqrt(a) * cfg.kld_z) ** 3
        need = np.where(k > 1, need, 1.0)
        ok = np.flatnonzero(np.arange(1, cand.shape[0] + 1) >= need)
        n = int(ok[0]) + 1 if ok.size else cand.shape[0]
        return int(min(max(n, cfg.n_min), cfg.n_max))

    # ------------------------------------------------------------------ estimate
    def estimate(self) -> tuple[Pose, Cov3]:
        """Weighted mean (circular for theta) and covariance of the particles; cached until
        the particles move."""
        key = (id(self.p), self._version)
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1], self._cache[2]
        w = self.wts
        x = float(np.dot(w, self.p[:, 0]))
        y = float(np.dot(w, self.p[:, 1]))
        th = math.atan2(
            float(np.dot(w, np.sin(self.p[:, 2]))), float(np.dot(w, np.cos(self.p[:, 2])))
        )
        d = self.p - np.array([x, y, th])
        d[:, 2] = _wrap(d[:, 2])
        c = (d * w[:, None]).T @ d
        r0, r1, r2 = (tuple(float(v) for v in row) for row in c)
        cov = ((r0[0], r0[1], r0[2]), (r1[0], r1[1], r1[2]), (r2[0], r2[1], r2[2]))
        self._cache = (key, (x, y, th), cov)
        return (x, y, th), cov

    @property
    def pose(self) -> Pose:
        return self.estimate()[0]

    @property
    def covariance(self) -> Cov3:
        return self.estimate()[1]


__all__ = ["LikelihoodField", "MclConfig", "SonarMCL"]
