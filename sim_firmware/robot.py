"""SimRobot: one simulated Pioneer = body physics + sonar ring + odometry error + battery.

Used by the firmware emulator (real or scaled time) and in-process by the control harness, so
`step` stays cheap: scalar Python for the kinematics, small numpy calls only near walls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .odometry import OdometryError, OdometryNoise, Pose
from .physics import Body, Limits, step_body, wrap_angle
from .sonar import SonarModel, SonarNoise

if TYPE_CHECKING:
    from protocol.geometry import RobotParams

    from .world import World


@dataclass(frozen=True)
class BatteryModel:
    """Slow linear sag with use (MobileSim starts at 13.0 V, §7.1); deterministic."""

    initial_v: float = 13.0
    minimum_v: float = 10.5
    idle_v_per_s: float = 2e-5  # electronics: ~0.07 V per hour
    v_per_m: float = 5e-4  # driving: ~0.5 V per km
    v_per_rad: float = 1e-4  # turning
    stall_v_per_s: float = 1e-3  # stalled motors draw high current


class SimRobot:
    """Simulated robot. Setpoints via `command`, time via `step`; all quantities SI.

    `sonar_model` picks the beam model (`cone`, `ray`, `polaroid`; docs/sonar-models.md);
    `noise=True` turns on that model's realistic sonar noise and the odometry error;
    `rays_per_cone` (None: the model's own count) resamples the cone or polaroid lobe.
    """

    def __init__(
        self,
        world: World,
        params: RobotParams,
        *,
        seed: int = 0,
        noise: bool = False,
        limits: Limits | None = None,
        sonar_noise: SonarNoise | None = None,
        odometry_noise: OdometryNoise | None = None,
        battery: BatteryModel | None = None,
        rays_per_cone: int | None = None,
        max_dt: float = 0.1,
        sonar_model: str = "cone",
    ) -> None:
        self.world = world
        self.params = params
        self.limits = limits if limits is not None else Limits.from_params(params)
        self.max_dt = max_dt
        self.battery = battery if battery is not None else BatteryModel()
        if sonar_noise is None:
            sonar_noise = SonarNoise.realistic(sonar_model) if noise else SonarNoise()
        if odometry_noise is None:
            odometry_noise = OdometryNoise.realistic() if noise else OdometryNoise()
        sonar_seq, odo_seq = np.random.SeedSequence(seed).spawn(2)  # independent streams
        self.sonar = SonarModel(
            params,
            sonar_noise,
            np.random.default_rng(sonar_seq),
            rays_per_cone=rays_per_cone,
            model=sonar_model,
        )
        x, y, th = world.start
        self.odometry = OdometryError(
            odometry_noise, np.random.default_rng(odo_seq), (x, y, th), params.wheel_base
        )
        self.body = Body(x, y, wrap_angle(th))
        self.v_cmd = 0.0
        self.w_cmd = 0.0
        self.time = 0.0  # simulated seconds
        self.distance = 0.0  # true path length (m)
        self.collisions = 0  # new contact events (rising edges of wall contact)
        self.stall_time = 0.0  # s spent stalled
        self.battery_v = self.battery.initial_v
        self._sonar_cache: NDArray[np.float64] | None = None

    # ------------------------------------------------------------------ commands
    def command(self, v: float, w: float) -> None:
        """Translational (m/s) and rotational (rad/s) setpoints; clamped by `limits`."""
        self.v_cmd = float(v)
        self.w_cmd = float(w)

    def halt(self) -> None:
        """Immediate stop (e-stop): zero setpoints and velocities."""
        self.v_cmd = self.w_cmd = 0.0
        self.body.v = self.body.w = 0.0

    def set_true_pose(self, x: float, y: float, theta: float) -> None:
        """Teleport (SIM_SET_POSE, §7.2): odometry unchanged, contact state recomputed on step."""
        self.body = Body(float(x), float(y), wrap_angle(float(theta)))
        self._sonar_cache = None

    def reset_odometry(self, pose: Pose = (0.0, 0.0, 0.0)) -> None:
        """Set the reported odometry pose (SETO / SIM_RESET)."""
        self.odometry.reset(pose)

    def reset(self, odometry: Pose | None = None) -> None:
        """Back to the world start, stopped (SIM_RESET §7.2); odometry to `odometry` or start."""
        x, y, th = self.world.start
        self.halt()
        self.set_true_pose(x, y, th)
        self.reset_odometry(odometry if odometry is not None else (x, y, wrap_angle(th)))

    # ------------------------------------------------------------------ simulation
    def step(self, dt: float) -> None:
        """Advance simulated time by `dt` s (split into sub-steps of at most `max_dt`)."""
        if dt < 0.0 or not math.isfinite(dt):
            raise ValueError(f"dt must be finite and >= 0, got {dt!r}")
        if dt == 0.0:
            return
        n = max(1, math.ceil(dt / self.max_dt - 1e-9))
        h = dt / n
        bat = self.battery
        for _ in range(n):
            was_touching = self.body.in_contact
            b = step_body(
                self.body, self.world, self.v_cmd, self.w_cmd, h, self.limits, self.params.radius
            )
            self.body = b
            self.odometry.update(b.distance, b.rotation)
            self.distance += abs(b.distance)
            if b.in_contact and not was_touching:
                self.collisions += 1
            drain = bat.idle_v_per_s * h + bat.v_per_m * abs(b.distance)
            drain += bat.v_per_rad * abs(b.rotation)
            if b.stalled:
                self.stall_time += h
                drain += bat.stall_v_per_s * h
            self.battery_v = max(bat.minimum_v, self.battery_v - drain)
        self.time += dt
        self._sonar_cache = None

    def sonar_ranges(self) -> NDArray[np.float64]:
        """Current sonar ranges (n_sonars,) m; one (noisy) sweep per step, cached until the next."""
        if self._sonar_cache is None:
            b = self.body
            self._sonar_cache = self.sonar.sweep(self.world, b.x, b.y, b.theta)
        return self._sonar_cache.copy()

    # ------------------------------------------------------------------ state
    @property
    def true_pose(self) -> Pose:
        b = self.body
        return (b.x, b.y, b.theta)

    @property
    def odom_pose(self) -> Pose:
        return self.odometry.pose

    @property
    def v(self) -> float:
        """True translational velocity (m/s)."""
        return self.body.v

    @property
    def w(self) -> float:
        """True rotational velocity (rad/s)."""
        return self.body.w

    @property
    def wheel_velocities(self) -> tuple[float, float]:
        """(left, right) wheel speeds (m/s) from v, w and the wheel base (§6.1)."""
        half = 0.5 * self.params.wheel_base * self.body.w
        return (self.body.v - half, self.body.v + half)

    @property
    def stalled(self) -> bool:
        """Both wheels stalled: the last step pushed into a wall (§4.1 stall bits)."""
        return self.body.stalled

    @property
    def bumped(self) -> tuple[int, int]:
        """(front, rear) bumper masks, bit i = segment i (§4.1 geometry, 5 per ring)."""
        return (self.body.bumpers_front, self.body.bumpers_rear)

    @property
    def moving(self) -> bool:
        return self.body.v != 0.0 or self.body.w != 0.0
