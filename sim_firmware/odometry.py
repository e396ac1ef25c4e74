"""Seeded odometry error model: true motion increments -> reported (dead-reckoned) odometry.

Two parts, as in Borenstein and Feng's analysis of differential-drive odometry (UMBmark, 1996):

* systematic, drawn once per run (one normal deviate each, scaled by the `OdometryNoise` field):
  - `distance_scale`: error of the mean wheel diameter; every reported distance is scaled by it;
  - `rotation_scale`: wheelbase error; the firmware divides the wheel difference by the nominal
    wheelbase, so every reported rotation is the true one times b_true / b_nominal;
  - `drift`: unequal wheel diameters (ratio 1 + e): driving straight, the encoders report a
    turn of about e / b rad per metre; this is that heading drift per metre of travel;
* random: a walk on distance and on heading that grows with the square root of the motion.

First order only: the small translation that unequal wheels report while turning on the spot is
left out. With `OdometryNoise()` (all zero) the reported odometry equals the true motion. Values
and derivation: docs/odometry-model.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .physics import wrap_angle

Pose = tuple[float, float, float]
_BUFFER = 4096  # normal deviates drawn per refill (keeps per-step cost low)


@dataclass(frozen=True)
class OdometryNoise:
    """Error magnitudes (standard deviations); zero everywhere means perfect odometry."""

    distance_scale: float = 0.0  # mean wheel-diameter error, relative (0.01 = 1 % on distance)
    rotation_scale: float = 0.0  # wheelbase error, relative (scales every reported rotation)
    drift: float = 0.0  # unequal wheel diameters: heading drift per metre travelled (rad/m)
    distance_walk: float = 0.0  # random walk on distance, m per sqrt(m)
    rotation_walk: float = 0.0  # random walk on heading, rad per sqrt(rad)

    @property
    def enabled(self) -> bool:
        return any(
            v != 0.0
            for v in (
                self.distance_scale,
                self.rotation_scale,
                self.drift,
                self.distance_walk,
                self.rotation_walk,
            )
        )

    @classmethod
    def realistic(cls) -> OdometryNoise:
        """Plausible Pioneer values: 1 % mean wheel diameter, 2 % wheelbase (7 mm on 357 mm),
        0.3 deg/m drift (wheel diameters ~0.2 % apart); standard deviations."""
        return cls(
            distance_scale=0.01,
            rotation_scale=0.02,
            drift=math.radians(0.3),
            distance_walk=0.002,
            rotation_walk=0.005,
        )


class OdometryError:
    """Integrates reported odometry from true (distance, rotation) increments per step."""

    def __init__(
        self,
        noise: OdometryNoise,
        rng: np.random.Generator,
        pose: Pose = (0.0, 0.0, 0.0),
        wheel_base: float = 0.357,
    ) -> None:
        self.noise = noise
        self.wheel_base = wheel_base
        self._rng = rng
        z = rng.standard_normal(3) if noise.enabled else np.zeros(3)
        # Systematic factors, fixed for the whole run.
        self.distance_factor = 1.0 + noise.distance_scale * float(z[0])
        self.rotation_factor = 1.0 + noise.rotation_scale * float(z[1])
        self.drift_per_m = noise.drift * float(z[2])
        self._walk = noise.distance_walk != 0.0 or noise.rotation_walk != 0.0
        self._normals: list[float] = []
        self.x, self.y, self.theta = pose
        self.left = 0.0  # cumulative reported wheel travel (m)
        self.right = 0.0

    @property
    def pose(self) -> Pose:
        return (self.x, self.y, self.theta)

    def reset(self, pose: Pose = (0.0, 0.0, 0.0)) -> None:
        """Set the reported pose (e.g. SIM_RESET, SETO); systematic errors are kept."""
        self.x, self.y, self.theta = pose

    def _normal(self) -> float:
        if not self._normals:
            self._normals = self._rng.standard_normal(_BUFFER).tolist()
        return self._normals.pop()

    def update(self, distance: float, rotation: float) -> None:
        """Apply one true increment: signed translation (m) and rotation (rad)."""
        if distance == 0.0 and rotation == 0.0:
            return
        ds = distance * self.distance_factor
        dth = rotation * self.rotation_factor + self.drift_per_m * distance
        if self._walk:
            ds += self.noise.distance_walk * math.sqrt(abs(distance)) * self._normal()
            dth += self.noise.rotation_walk * math.sqrt(abs(rotation)) * self._normal()
        # Same constant-curvature arc as the body (physics.step_body).
        half = 0.5 * dth
        chord = ds * (math.sin(half) / half if abs(half) > 1e-9 else 1.0 - half * half / 6.0)
        mid = self.theta + half
        self.x += chord * math.cos(mid)
        self.y += chord * math.sin(mid)
        self.theta = wrap_angle(self.theta + dth)
        half_b = 0.5 * self.wheel_base * dth
        self.left += ds - half_b
        self.right += ds + half_b
