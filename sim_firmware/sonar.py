"""Sonar ring: casts every disc's beam rays into the world; the beam model makes the readings.

The beam descriptions (ray offsets, lobe, echo rule, noise defaults) live in the pure module
`control.sonar_beam`, shared with mapping and localisation; this module only does the geometry
against a `World`: per ray the distance from the transducer (poses §6.3), |cos| of the angle
between beam and wall normal, whether the hit lies at a segment end that is a corner or a free
edge (not a straight joint between two pieces of one wall), and, for
multipath, the length of the path via one more specular reflection. Models (`cone` is the
default and the original emulator model): `docs/sonar-models.md`. Readings are
`sonar_max_range` (5 m) when nothing echoes.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from control.sonar_beam import MODELS, BeamModel, BeamNoise, beam_model

if TYPE_CHECKING:
    from protocol.geometry import RobotParams

    from .world import World

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

SonarNoise = BeamNoise  # the emulator's historical name; one class
SONAR_MODELS = MODELS
_NUDGE = 1e-6  # m, a reflected ray starts this far off the wall it leaves
_JOIN = 1e-6  # m, segment ends closer than this (after rounding) are one joint


def real_vertices(segments: FloatArray) -> BoolArray:
    """(N, 2) flags per segment start / end: a corner or a free end (an edge), False only where
    exactly two segments meet in a straight line (a wall drawn in pieces has no corner there)."""
    n = segments.shape[0]
    if n == 0:
        return np.zeros((0, 2), dtype=bool)
    ends = np.r_[segments[:, :2], segments[:, 2:]]  # row k < n: start of k; else end of k - n
    d = segments[:, 2:] - segments[:, :2]
    u = d / np.hypot(d[:, 0], d[:, 1])[:, None]
    away = np.r_[u, -u]  # from each end point into its own segment
    key = np.round(ends / _JOIN).astype(np.int64)
    _, inv, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    real = count[inv] != 2
    order = np.argsort(inv, kind="stable")
    pairs = order[count[inv[order]] == 2]  # consecutive rows share one joint
    a, b = pairs[0::2], pairs[1::2]
    cross = away[a, 0] * away[b, 1] - away[a, 1] * away[b, 0]
    dot = (away[a] * away[b]).sum(axis=1)
    straight = (np.abs(cross) < 1e-9) & (dot < 0.0)
    real[a] = ~straight
    real[b] = ~straight
    out: BoolArray = real.reshape(2, n).T.copy()
    return out


class SonarModel:
    """Simulated sonar ring for one robot class; `sweep` fires all discs at a true pose.

    `model` is a name from `SONAR_MODELS` or a `BeamModel`; `rays_per_cone` overrides the
    model's ray count (None: the model's own, 5 for the cone). The cone spans the robot class's
    `sonar_fov`.
    """

    def __init__(
        self,
        params: RobotParams,
        noise: SonarNoise | None = None,
        rng: np.random.Generator | None = None,
        rays_per_cone: int | None = None,
        *,
        model: str | BeamModel = "cone",
    ) -> None:
        if rays_per_cone is not None and rays_per_cone < 1:
            raise ValueError("rays_per_cone must be >= 1")
        if isinstance(model, BeamModel):
            self.beam = model
        elif model == "cone":
            self.beam = beam_model("cone", rays=rays_per_cone, half_angle=params.sonar_fov / 2)
        else:
            self.beam = beam_model(model, rays=rays_per_cone)
        self.noise = noise if noise is not None else SonarNoise()
        if self.noise.enabled and rng is None:
            raise ValueError("SonarModel with noise needs a seeded rng")
        self.rng = rng
        self.n = len(params.sonars)
        self.rays = self.beam.rays
        self.max_range = params.sonar_max_range
        offsets = self.beam.offsets
        self._lx = np.repeat([s.x for s in params.sonars], self.rays)
        self._ly = np.repeat([s.y for s in params.sonars], self.rays)
        self._la = (np.array([s.heading for s in params.sonars])[:, None] + offsets).ravel()
        self._cos_crit = self.beam.cos_critical(self.noise)
        self._origins = np.empty((self.n * self.rays, 2))
        self._vertices: tuple[World, BoolArray] | None = None  # real_vertices of the last world

    @property
    def model(self) -> str:
        return self.beam.name

    def sweep(self, world: World, x: float, y: float, theta: float) -> FloatArray:
        """Ranges (n_sonars,) in metres from a true pose; max_range where there is no echo."""
        c = math.cos(theta)
        s = math.sin(theta)
        o = self._origins
        o[:, 0] = x + c * self._lx - s * self._ly
        o[:, 1] = y + s * self._lx + c * self._ly
        angles = self._la + theta
        dist, seg = world.raycast_ex(o, angles, self.max_range)
        shape = (self.n, self.rays)
        cos_inc = vertex = None
        if self._cos_crit is not None:
            cos_inc, vertex = self._surface(world, o, angles, dist, seg)
        multipath = None
        if self.noise.multipath and cos_inc is not None:
            ci, vx = cos_inc, vertex

            def multipath(mask: BoolArray) -> FloatArray:
                return self._multipath(world, o, angles, dist, seg, ci, vx, mask)

        return self.beam.reading(
            dist.reshape(shape),
            None if cos_inc is None else cos_inc.reshape(shape),
            max_range=self.max_range,
            vertex=None if vertex is None else vertex.reshape(shape),
            noise=self.noise,
            rng=self.rng,
            multipath=multipath,
        )

    # ------------------------------------------------------------------ geometry
    def _surface(
        self, world: World, o: FloatArray, angles: FloatArray, dist: FloatArray, seg: IntArray
    ) -> tuple[FloatArray, BoolArray | None]:
        """|cos incidence| and the vertex flag per ray. Hits on anything but a wall segment
        (e.g. another robot's round body) echo like a normal-incidence surface."""
        cos_inc = np.ones(dist.shape[0])
        hit = (seg >= 0) & (seg < world.n_segments) & np.isfinite(dist)
        e = world.segments[seg[hit]]
        ex = e[:, 2] - e[:, 0]
        ey = e[:, 3] - e[:, 1]
        a = angles[hit]
        # |cos(incidence)| = |beam x wall| / |wall|
        cos_inc[hit] = np.abs(np.cos(a) * ey - np.sin(a) * ex) / np.hypot(ex, ey)
        if self.beam.vertex_radius <= 0.0:
            return cos_inc, None
        d = dist[hit]
        hx = o[hit, 0] + d * np.cos(a)
        hy = o[hit, 1] + d * np.sin(a)
        if self._vertices is None or self._vertices[0] is not world:
            self._vertices = (world, real_vertices(world.segments))
        real = self._vertices[1][seg[hit]]
        tol = self.beam.vertex_tolerance(d)
        near_a = real[:, 0] & (np.hypot(hx - e[:, 0], hy - e[:, 1]) <= tol)
        near_b = real[:, 1] & (np.hypot(hx - e[:, 2], hy - e[:, 3]) <= tol)
        vertex = np.zeros(dist.shape[0], dtype=bool)
        vertex[hit] = near_a | near_b
        return cos_inc, vertex

    def _multipath(
        self,
        world: World,
        o: FloatArray,
        angles: FloatArray,
        dist: FloatArray,
        seg: IntArray,
        cos_inc: FloatArray,
        vertex: BoolArray | None,
        readings: BoolArray,
    ) -> FloatArray:
        """Per reading in `readings`: the shortest path via one more specular reflection whose
        second surface echoes back the same way (np.inf if none within range)."""
        assert self._cos_crit is not None
        out = np.full(self.n, np.inf)
        on_wall = (seg >= 0) & (seg < world.n_segments) & np.isfinite(dist)
        lost = on_wall & (cos_inc < self._cos_crit)
        if vertex is not None:
            lost &= ~vertex
        rays = np.flatnonzero(lost & np.repeat(readings, self.rays))
        if rays.size == 0:
            return out
        e = world.segments[seg[rays]]
        ex = e[:, 2] - e[:, 0]
        ey = e[:, 3] - e[:, 1]
        length = np.hypot(ex, ey)
        ux = ex / length
        uy = ey / length
        a = angles[rays]
        d = dist[rays]
        dx = np.cos(a)
        dy = np.sin(a)
        dot = dx * ux + dy * uy
        rx = 2.0 * dot * ux - dx  # mirror the beam about the wall
        ry = 2.0 * dot * uy - dy
        start = np.c_[o[rays, 0] + d * dx + _NUDGE * rx, o[rays, 1] + d * dy + _NUDGE * ry]
        ang2 = np.arctan2(ry, rx)
        d2, seg2 = world.raycast_ex(start, ang2, self.max_range)
        cos2, vert2 = self._surface(world, start, ang2, d2, seg2)
        echo2 = self.beam.echoes(cos2, vert2, self.noise)
        total = np.where(echo2 & np.isfinite(d2), d + _NUDGE + d2, np.inf)
        np.minimum.at(out, rays // self.rays, total)
        return out
