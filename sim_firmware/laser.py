"""Simulated SICK LMS200 on a Pioneer, as MobileSim serves it (docs/laser.md).

The firmware configures it with the simulator's laser commands (field of view start/end in whole
degrees from the centre, increment in 1/100 deg, enable 0/1/2) and, while enabled, sends one
whole scan after every SIP, split into 0x60/0x61 packets (`protocol.laser.encode_scan`).

Geometry: rays from the mounting pose (`LaserConfig.x, y, heading`, robot frame) cast with
`World.raycast_ex`; readings run from the start angle to the end angle, counter-clockwise.
A ray without a hit within `max_range` reads `max_range` (the LMS200's "no echo" is its maximum
distance, 32 m in its 8 m/32 m modes). Seeded Gaussian range noise (LMS200: about +-15 mm
systematic, 5 mm sigma statistical in mm mode) and an optional dropout rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from protocol.laser import DEFAULT_MOUNT, MAX_RANGE_MM, encode_scan

if TYPE_CHECKING:
    from .world import World

FloatArray = NDArray[np.float64]
MAX_READINGS = 361  # 180 deg at 0.5 deg: the LMS200's densest 180 deg scan


@dataclass(frozen=True)
class LaserNoise:
    range_sigma: float = 0.0  # m
    dropout: float = 0.0  # probability that a reading reads max_range

    @classmethod
    def realistic(cls) -> LaserNoise:
        """LMS200 data sheet order of magnitude: 1 cm sigma, no dropouts indoors."""
        return cls(range_sigma=0.01)

    @property
    def enabled(self) -> bool:
        return self.range_sigma > 0.0 or self.dropout > 0.0


@dataclass(frozen=True)
class LaserConfig:
    """Mounting pose (m, rad, robot frame; ARIA's Pioneer LaserX/Y/Th) and range limit."""

    x: float = DEFAULT_MOUNT[0]
    y: float = DEFAULT_MOUNT[1]
    heading: float = DEFAULT_MOUNT[2]
    max_range: float = MAX_RANGE_MM / 1000.0


class SimLaser:
    """State (what the client configured) + model (ray cast, noise) of one simulated laser."""

    def __init__(
        self,
        config: LaserConfig | None = None,
        noise: LaserNoise | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.config = config if config is not None else LaserConfig()
        self.noise = noise if noise is not None else LaserNoise()
        if self.noise.enabled and rng is None:
            raise ValueError("SimLaser with noise needs a seeded rng")
        self.rng = rng
        self.reset()

    def reset(self) -> None:
        """Power-on / new-session state: off, -90..+90 deg at 1 deg (MobileSim's defaults)."""
        self.start_deg = -90
        self.end_deg = 90
        self.increment_deg = 1.0
        self.mode = 0  # 0 off, 1 plain packets 0x60, 2 extended 0x61
        self.scans_sent = 0
        self._last_pose: tuple[float, float, float] | None = None

    # -- commands --------------------------------------------------------------------------
    def set_start(self, deg: int) -> None:
        self.start_deg = max(-180, min(180, deg))

    def set_end(self, deg: int) -> None:
        self.end_deg = max(-180, min(180, deg))

    def set_increment(self, hundredths: int) -> None:
        """Increment in 1/100 degree; values that would exceed MAX_READINGS are ignored."""
        inc = abs(hundredths) / 100.0
        if inc > 0.0 and self._count(inc) <= MAX_READINGS:
            self.increment_deg = inc

    def enable(self, mode: int) -> None:
        self.mode = mode if mode in (0, 1, 2) else 2
        self._last_pose = None

    @property
    def enabled(self) -> bool:
        return self.mode != 0

    # -- geometry --------------------------------------------------------------------------
    def _count(self, inc: float) -> int:
        span = abs(self.end_deg - self.start_deg)
        return math.floor(span / inc + 1e-9) + 1

    def angles(self) -> FloatArray:
        """Reading directions (rad, laser frame), from min(start, end) counter-clockwise."""
        lo = min(self.start_deg, self.end_deg)
        n = min(self._count(self.increment_deg), MAX_READINGS)
        return np.radians(lo + self.increment_deg * np.arange(n))

    def scan(self, world: World, x: float, y: float, theta: float) -> FloatArray:
        """Ranges (m) of one scan from the robot's true pose; max_range where nothing echoes."""
        c = self.config
        ox = x + math.cos(theta) * c.x - math.sin(theta) * c.y
        oy = y + math.sin(theta) * c.x + math.cos(theta) * c.y
        a = self.angles() + theta + c.heading
        origins = np.empty((a.shape[0], 2))
        origins[:, 0] = ox
        origins[:, 1] = oy
        dist, _ = world.raycast_ex(origins, a, c.max_range)
        if self.noise.enabled:
            assert self.rng is not None
            gauss = self.rng.standard_normal(a.shape[0])  # same draws per scan, seed => sequence
            drop = self.rng.random(a.shape[0]) < self.noise.dropout
            echo = np.isfinite(dist) & ~drop
            dist = np.where(echo, np.maximum(dist + gauss * self.noise.range_sigma, 0.0), np.inf)
        return np.minimum(dist, c.max_range)

    def packets(self, world: World, pose: tuple[float, float, float]) -> list[bytes]:
        """The framed packets of one scan at `pose` (empty while disabled)."""
        if not self.enabled:
            return []
        ranges = self.scan(world, *pose)
        mm = [min(round(r * 1000.0), 0xFFFF) for r in ranges.tolist()]
        moved = self._last_pose is not None and self._last_pose != pose
        self._last_pose = pose
        self.scans_sent += 1
        x, y, th = pose
        return encode_scan(
            mm,
            extended=self.mode == 2,
            moved=moved,
            pose=(_s16(x * 1000.0), _s16(y * 1000.0), _s16(math.degrees(th))),
        )


def seeded_laser(seed: int, noise: bool) -> SimLaser:
    """The emulator's laser for the robot seeded ``seed`` (its own stream of that seed, so the
    robot's odometry/sonar noise does not depend on whether the laser is on)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2,)))
    return SimLaser(noise=LaserNoise.realistic() if noise else LaserNoise(), rng=rng)


def _s16(v: float) -> int:
    return max(-32768, min(32767, round(v)))
