"""Sonar ring model: each disc is a cone (15 deg, §6.2/control notes §1.5) of several rays.

A reading is the minimum over the cone's rays, measured from the transducer (poses §6.3), and
`sonar_max_range` (5 m) when nothing echoes. Optional seeded noise: Gaussian range error, random
dropouts (no echo) and specular misses (a ray whose angle between beam and wall normal exceeds a
threshold reflects away and returns nothing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from protocol.geometry import RobotParams

    from .world import World

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SonarNoise:
    """Noise settings; the default (all off) gives exact geometric ranges."""

    range_sigma: float = 0.0  # m, constant part of the Gaussian range error
    range_sigma_rel: float = 0.0  # additional fraction of the range
    dropout: float = 0.0  # probability that a reading has no echo
    specular_angle: float | None = None  # rad; incidence beyond it loses the ray's echo

    @property
    def enabled(self) -> bool:
        return bool(self.range_sigma or self.range_sigma_rel or self.dropout or self.specular_angle)

    @classmethod
    def realistic(cls) -> SonarNoise:
        """Plausible Polaroid-ring values: 1 cm + 1 %, 1 % dropouts, specular beyond 70 deg."""
        return cls(
            range_sigma=0.01, range_sigma_rel=0.01, dropout=0.01, specular_angle=math.radians(70)
        )


class SonarModel:
    """Simulated sonar ring for one robot class; `sweep` fires all discs at a true pose."""

    def __init__(
        self,
        params: RobotParams,
        noise: SonarNoise | None = None,
        rng: np.random.Generator | None = None,
        rays_per_cone: int = 5,
    ) -> None:
        if rays_per_cone < 1:
            raise ValueError("rays_per_cone must be >= 1")
        self.noise = noise if noise is not None else SonarNoise()
        if self.noise.enabled and rng is None:
            raise ValueError("SonarModel with noise needs a seeded rng")
        self.rng = rng
        self.n = len(params.sonars)
        self.rays = rays_per_cone
        self.max_range = params.sonar_max_range
        if rays_per_cone == 1:
            offsets = np.zeros(1)
        else:  # evenly over the cone, edges included (odd counts include the axis)
            offsets = np.linspace(-params.sonar_fov / 2, params.sonar_fov / 2, rays_per_cone)
        self._lx = np.repeat([s.x for s in params.sonars], rays_per_cone)
        self._ly = np.repeat([s.y for s in params.sonars], rays_per_cone)
        self._la = (np.array([s.heading for s in params.sonars])[:, None] + offsets).ravel()
        spec = self.noise.specular_angle
        self._cos_spec = math.cos(spec) if spec is not None else None
        self._origins = np.empty((self.n * rays_per_cone, 2))

    def sweep(self, world: World, x: float, y: float, theta: float) -> FloatArray:
        """Ranges (n_sonars,) in metres from a true pose; max_range where there is no echo."""
        c = math.cos(theta)
        s = math.sin(theta)
        o = self._origins
        o[:, 0] = x + c * self._lx - s * self._ly
        o[:, 1] = y + s * self._lx + c * self._ly
        angles = self._la + theta
        dist, seg = world.raycast_ex(o, angles, self.max_range)
        if self._cos_spec is not None:
            hit = seg >= 0
            e = world.segments[seg[hit]]
            ex = e[:, 2] - e[:, 0]
            ey = e[:, 3] - e[:, 1]
            a = angles[hit]
            # |cos(incidence)| = |beam x wall| / |wall|
            cos_inc = np.abs(np.cos(a) * ey - np.sin(a) * ex) / np.hypot(ex, ey)
            lost = np.flatnonzero(hit)[cos_inc < self._cos_spec]
            dist[lost] = np.inf
        ranges = dist.reshape(self.n, self.rays).min(axis=1)
        if self.noise.enabled:
            ranges = self._add_noise(ranges)
        return np.minimum(ranges, self.max_range)

    def _add_noise(self, ranges: FloatArray) -> FloatArray:
        assert self.rng is not None
        nz = self.noise
        # Always draw the same amount per sweep: a seed gives one sequence whatever the world.
        gauss = self.rng.standard_normal(self.n)
        drop = self.rng.random(self.n) < nz.dropout
        echo = np.isfinite(ranges)
        noisy = ranges + gauss * (nz.range_sigma + nz.range_sigma_rel * np.where(echo, ranges, 0))
        return np.where(echo & ~drop, np.maximum(noisy, 0.0), np.inf)
