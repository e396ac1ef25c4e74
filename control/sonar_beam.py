"""Sonar beam models: how one sonar disc turns the surfaces in its lobe into one reading.

The emulator (`sim_firmware.sonar`), the occupancy grid (inverse sensor model) and Monte Carlo
localisation (forward likelihood) use these same descriptions, so a map or a particle filter
built on a model sees the beam the emulator simulates. Pure numpy, no world and no robot here:
the caller casts the rays and hands over per-ray geometry. Models and sources:
`docs/sonar-models.md`.

Interface
---------
``beam_model(name, *, rays=None, half_angle=None) -> BeamModel``; names in ``MODELS``:

* ``"cone"``: the emulator's original model, 5 rays over a 15 deg cone, the nearest ray wins;
  specular loss only as part of the noise (beyond 70 deg per ray).
* ``"ray"``: one ray on the disc axis (half_angle 0), every surface echoes (MobileSim / AMRISim,
  Stage's ``"single"`` ranger projection).
* ``"polaroid"``: the Polaroid 6500 module with a 600-series transducer: a +-12.9 deg main lobe
  sampled by 9 rays, first echo wins, smooth surfaces echo only below a 15 deg incidence per
  ray, segment ends (corners, edges) always echo, specular loss may give a multipath reading.

A `BeamModel` ``m`` has

* ``m.offsets`` (k,) rad: ray directions relative to the disc axis, ascending, the axis included
  for odd k; ``m.rays`` == k; ``m.half_angle`` rad (the lobe the rays span);
* ``m.critical_angle`` rad or None: a ray whose angle between beam and surface normal exceeds it
  gets no echo from a smooth surface (None: every surface echoes);
* ``m.vertex_radius`` m (0: off): a ray hitting within ``m.vertex_tolerance(dist)`` of a segment
  end echoes whatever the incidence (corner reflector / edge);
* ``m.noise``: the model's realistic `BeamNoise` (what ``noise=True`` means);
* ``m.echoes(cos_inc, vertex, noise)`` -> bool per ray: does this ray's surface echo;
* ``m.reading(dist, cos_inc, max_range=..., vertex=..., noise=..., rng=..., multipath=...)``
  -> (n,) readings from (n, k) per-ray distances (np.inf: nothing within range) and
  |cos incidence|; readings are in [0, max_range], max_range meaning no echo;
* ``m.range_sigma(r, noise=m.noise)``: standard deviation of the range error at true range r
  (for a forward likelihood; the uniform part enters with its variance). Note the default: the
  realistic noise here, while `reading` and `echoes` without ``noise`` mean noise off.

Seeding: `reading` draws a fixed number of deviates per call from ``rng`` (n normals, n
uniforms for dropouts, plus n each for the uniform error and for multipath when the noise has
them), so one seed gives one sequence whatever the world.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
# Multipath callback: mask (n,) of readings that take a multipath path -> (n,) path lengths (m),
# np.inf where no multipath echo exists.
MultipathFn = Callable[[BoolArray], FloatArray]

MODELS: tuple[str, ...] = ("cone", "ray", "polaroid")

# Polaroid 600-series transducer on a 6500 module (docs/sonar-models.md).
SOUND_SPEED = 343.0  # m/s in air at 20 deg C
POLAROID_FREQUENCY = 49.4e3  # Hz
POLAROID_RADIUS = 0.019  # m, radius of the vibrating foil (38 mm face)
# First null of a baffled circular piston: sin(theta) = 0.61 lambda / a -> 12.9 deg.
POLAROID_HALF_ANGLE = math.asin(0.61 * SOUND_SPEED / POLAROID_FREQUENCY / POLAROID_RADIUS)


@dataclass(frozen=True)
class BeamNoise:
    """Random parts of a model; the default (all zero) gives exact geometric readings."""

    range_sigma: float = 0.0  # m, constant part of the Gaussian range error
    range_sigma_rel: float = 0.0  # additional fraction of the range
    range_uniform: float = 0.0  # m, half-width of a uniform range error (Stage's `noise`)
    dropout: float = 0.0  # probability that a reading has no echo
    specular_angle: float | None = None  # rad; incidence beyond it also loses the ray's echo
    multipath: float = 0.0  # probability that a specular loss returns a multipath reading

    @property
    def enabled(self) -> bool:
        return bool(
            self.range_sigma
            or self.range_sigma_rel
            or self.range_uniform
            or self.dropout
            or self.specular_angle
            or self.multipath
        )

    @classmethod
    def realistic(cls, model: str = "cone") -> BeamNoise:
        """The realistic noise of `model` (default the cone: 1 cm + 1 %, 1 % dropouts, 70 deg)."""
        return beam_model(model).noise


_CONE_NOISE = BeamNoise(
    range_sigma=0.01, range_sigma_rel=0.01, dropout=0.01, specular_angle=math.radians(70)
)
# AMRISim's StageInterface::configSonar: uniform +-0.5 mm, nothing else.
_RAY_NOISE = BeamNoise(range_uniform=0.0005)
# 6500 datasheet accuracy ~1 % of range; dropouts and multipath share are free choices.
_POLAROID_NOISE = BeamNoise(range_sigma=0.01, range_sigma_rel=0.01, dropout=0.02, multipath=0.5)


@dataclass(frozen=True, eq=False)
class BeamModel:
    """One sonar disc's beam: ray offsets, echo rule, realistic noise (see module docstring)."""

    name: str
    offsets: FloatArray
    half_angle: float
    critical_angle: float | None = None
    vertex_radius: float = 0.0
    noise: BeamNoise = field(default_factory=BeamNoise)

    def __post_init__(self) -> None:
        offsets = np.array(self.offsets, dtype=np.float64).reshape(-1)
        offsets.setflags(write=False)  # shared by every user of the model
        object.__setattr__(self, "offsets", offsets)

    @property
    def rays(self) -> int:
        return int(self.offsets.shape[0])

    @property
    def spacing(self) -> float:
        """Angle between neighbouring rays (rad); the full lobe for a single ray."""
        return 2.0 * self.half_angle / (self.rays - 1) if self.rays > 1 else 2.0 * self.half_angle

    def cos_critical(self, noise: BeamNoise | None = None) -> float | None:
        """cos of the smallest incidence that loses a ray's echo (model or noise), or None."""
        angles = [a for a in (self.critical_angle, noise and noise.specular_angle) if a]
        return math.cos(min(angles)) if angles else None

    def vertex_tolerance(self, dist: FloatArray) -> FloatArray:
        """Distance (m) from a segment end within which a hit at `dist` counts as the vertex:
        `vertex_radius` plus the gap between neighbouring rays there, so the sampled lobe
        cannot step over a corner."""
        return self.vertex_radius + np.asarray(dist) * self.spacing

    def echoes(
        self,
        cos_inc: FloatArray,
        vertex: BoolArray | None = None,
        noise: BeamNoise | None = None,
    ) -> BoolArray:
        """Per ray: does the surface hit return an echo (incidence rule, vertices always)."""
        cos_c = self.cos_critical(noise)
        if cos_c is None:
            return np.ones(np.shape(cos_inc), dtype=bool)
        echo: BoolArray = ~(np.asarray(cos_inc) < cos_c)
        if vertex is not None and self.vertex_radius > 0.0:
            echo |= vertex
        return echo

    def range_sigma(self, r: FloatArray | float, noise: BeamNoise | None = None) -> FloatArray:
        """Standard deviation (m) of the range error at true range `r` (default: realistic)."""
        nz = self.noise if noise is None else noise
        s = nz.range_sigma + nz.range_sigma_rel * np.asarray(r, dtype=np.float64)
        return np.sqrt(s * s + nz.range_uniform**2 / 3.0)

    def reading(
        self,
        dist: FloatArray,
        cos_inc: FloatArray | None,
        *,
        max_range: float,
        vertex: BoolArray | None = None,
        noise: BeamNoise | None = None,
        rng: np.random.Generator | None = None,
        multipath: MultipathFn | None = None,
    ) -> FloatArray:
        """Readings (n,) from per-ray `dist` (n, k) m and `cos_inc` (n, k) |cos incidence|.

        The reading is the nearest echoing ray; none echoing gives max_range. `cos_inc` may be
        None when the model and noise have no incidence rule. With `noise` enabled (needs
        `rng`): a reading lost only to specular reflection takes, with probability
        `noise.multipath`, the length `multipath(mask)` returns (np.inf: still no echo); then
        Gaussian and uniform range error and dropouts.
        """
        nz = noise if noise is not None else BeamNoise()
        cos_c = self.cos_critical(nz)
        if cos_c is None:
            r = dist.min(axis=1)
        else:
            if cos_inc is None:
                raise ValueError(f"sonar model {self.name!r} needs cos_inc")
            r = np.where(self.echoes(cos_inc, vertex, nz), dist, np.inf).min(axis=1)
        if nz.enabled:
            if rng is None:
                raise ValueError("sonar noise needs a seeded rng")
            r = self._noisy(r, dist, nz, rng, multipath)
        return np.minimum(r, max_range)

    def _noisy(
        self,
        r: FloatArray,
        dist: FloatArray,
        nz: BeamNoise,
        rng: np.random.Generator,
        multipath: MultipathFn | None,
    ) -> FloatArray:
        n = int(r.shape[0])
        # Fixed draws per call (the cone's order: normals, then dropouts, as it always was).
        gauss = rng.standard_normal(n)
        drop = rng.random(n) < nz.dropout
        uni = rng.uniform(-1.0, 1.0, n) if nz.range_uniform else None
        if nz.multipath:
            take = (rng.random(n) < nz.multipath) & ~np.isfinite(r) & np.isfinite(dist).any(axis=1)
            if multipath is not None and take.any():
                r = np.where(take, multipath(take), r)
        echo = np.isfinite(r)
        noisy = r + gauss * (nz.range_sigma + nz.range_sigma_rel * np.where(echo, r, 0))
        if uni is not None:
            noisy = noisy + uni * nz.range_uniform
        out: FloatArray = np.where(echo & ~drop, np.maximum(noisy, 0.0), np.inf)
        return out


def _spread(half_angle: float, rays: int) -> FloatArray:
    """`rays` offsets evenly over [-half, +half], edges included (odd counts include the axis)."""
    if rays < 1:
        raise ValueError("a beam needs >= 1 ray")
    if rays == 1:
        return np.zeros(1)
    return np.linspace(-half_angle, half_angle, rays)


def beam_model(name: str, *, rays: int | None = None, half_angle: float | None = None) -> BeamModel:
    """The named model; `rays` / `half_angle` override the lobe sampling (not for "ray")."""
    if name == "cone":
        half = math.radians(7.5) if half_angle is None else half_angle
        offsets = _spread(half, 5 if rays is None else rays)
        return BeamModel("cone", offsets, half, noise=_CONE_NOISE)
    if name == "ray":
        if rays not in (None, 1):
            raise ValueError("the 'ray' model has exactly one ray")
        return BeamModel("ray", np.zeros(1), 0.0, noise=_RAY_NOISE)  # no lobe: the axis only
    if name == "polaroid":
        half = POLAROID_HALF_ANGLE if half_angle is None else half_angle
        return BeamModel(
            "polaroid",
            _spread(half, 9 if rays is None else rays),
            half,
            critical_angle=math.radians(15.0),
            vertex_radius=0.02,
            noise=_POLAROID_NOISE,
        )
    raise ValueError(f"unknown sonar model {name!r}; choose one of {', '.join(MODELS)}")


__all__ = [
    "MODELS",
    "POLAROID_HALF_ANGLE",
    "BeamModel",
    "BeamNoise",
    "beam_model",
]
