"""Behaviour-coordination baselines on the navigator interface (docs/control-design.md §4).

- PriorityNavigator: subsumption-style fixed priorities OA > CN > WF > GS with hysteresis.
- LowestCovarianceNavigator: same controllers, covariances and supervisor as the fused
  navigator, but selects the lowest-covariance active controller (winner-takes-all, no fusion).
- SchemaNavigator: AuRA motor-schema superposition (Arkin 1989; Balch's avoid magnitude).
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import dataclass, field

from control.controllers import ControlOutput, Point, Pose, sat
from control.navigator import FusedNavigator, NavigatorConfig
from control.perception import Features, Perception, PerceptionConfig, SonarPoseLike


class LowestCovarianceNavigator(FusedNavigator):
    """Selection instead of fusion: (u, w) of argmin_i R_i over the active controllers."""

    def _combine(
        self, outs: dict[str, ControlOutput], covs: list[float], act: list[bool], f: Features
    ) -> tuple[float, float]:
        best = min((c, i) for i, (c, a) in enumerate(zip(covs, act, strict=True)) if a)[1]
        o = outs[self.names[best]]
        return o.u, o.w


@dataclass(frozen=True, slots=True)
class PriorityConfig:
    oa_range: float = 0.6  # m, front clearance that hands control to OA
    hold: float = 0.5  # s, minimum dwell before switching (hysteresis)


class PriorityNavigator(FusedNavigator):
    """Fixed-priority arbitration (Brooks 1986): the first applicable layer suppresses the rest."""

    def __init__(
        self,
        config: NavigatorConfig | None = None,
        *,
        sonar_poses: Sequence[SonarPoseLike],
        priority: PriorityConfig | None = None,
    ) -> None:
        super().__init__(config, sonar_poses=sonar_poses)
        self.pcfg = priority or PriorityConfig()
        self.current = "GS"
        self.since = 0.0

    def reset(self) -> None:
        super().reset()
        self.current, self.since = "GS", 0.0

    def _desired(self, f: Features) -> str:
        if min(f.d_f, f.d_fl, f.d_fr) < self.pcfg.oa_range:
            return "OA"
        if f.in_context["CN"]:
            return "CN"
        if f.wall_l or f.wall_r:
            if f.wall_l and f.wall_r:
                return "WF_L" if f.dist_l <= f.dist_r else "WF_R"
            return "WF_L" if f.wall_l else "WF_R"
        return "GS"

    def _combine(
        self, outs: dict[str, ControlOutput], covs: list[float], act: list[bool], f: Features
    ) -> tuple[float, float]:
        want = self._desired(f)
        if want != self.current and (want == "OA" or self.t - self.since >= self.pcfg.hold):
            self.current, self.since = want, self.t
        cur = self.current
        if cur in ("CN", "WF_L", "WF_R") and not f.in_context[cur]:
            cur = "GS"  # its state variables vanished: fall through to the lowest layer
        o = outs[cur]
        return o.u, o.w


@dataclass(frozen=True, slots=True)
class SchemaConfig:
    """docs/control-design.md §4.1 PROPOSAL gains."""

    g_goal: float = 1.0
    g_obs: float = 1.5
    sphere: float = 1.0  # m, sphere of influence S
    safety: float = 0.25  # m, safety zone R
    huge: float = 10.0  # magnitude inside the safety zone
    g_noise: float = 0.1
    persistence: float = 1.0  # s
    k_w: float = 1.5
    u_max: float = 0.3
    w_max: float = 1.0
    use_max: bool = True  # Balch: max magnitude instead of the sum
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)


@dataclass(slots=True)
class SchemaDiag:
    vx: float
    vy: float
    features: Features
    goal_distance: float


class SchemaNavigator:
    """Motor schemas: gain-weighted vector sum of move-to-goal, avoid-obstacle and noise."""

    def __init__(
        self,
        config: SchemaConfig | None = None,
        *,
        sonar_poses: Sequence[SonarPoseLike],
        seed: int = 0,
    ) -> None:
        self.cfg = config or SchemaConfig()
        self.perception = Perception(sonar_poses, self.cfg.perception)
        self.seed = seed
        self.reset()

    def reset(self) -> None:
        self.rng = random.Random(self.seed)
        self.noise = (0.0, 0.0)
        self.noise_t = math.inf
        self.t = 0.0

    def new_goal(self) -> None:
        self.reset()  # no pose estimate to carry on

    def track(self, ranges: Sequence[float], odom: Pose, dt: float) -> Pose:
        return odom

    def step(
        self, ranges: Sequence[float], pose: Pose, goal: Point, dt: float
    ) -> tuple[float, float, SchemaDiag]:
        cfg, ring = self.cfg, self.perception.ring
        self.t += dt
        f = self.perception.features(ranges)
        x, y, th = pose
        gx, gy = goal[0] - x, goal[1] - y
        rho = math.hypot(gx, gy)
        c, s = math.cos(th), math.sin(th)
        # move-to-goal: unit vector in the robot frame
        vx, vy = 0.0, 0.0
        if rho > 1e-9:
            vx, vy = cfg.g_goal * (c * gx + s * gy) / rho, cfg.g_goal * (-s * gx + c * gy) / rho
        # avoid-obstacle: away from each echo point
        ox = oy = mx = 0.0
        for k in range(len(ring.idx)):
            d = f.r[k]
            if d >= cfg.sphere:
                continue
            m = cfg.huge if d <= cfg.safety else (cfg.sphere - d) / (cfg.sphere - cfg.safety)
            px, py = ring.x[k] + d * ring.c[k], ring.y[k] + d * ring.s[k]
            n = math.hypot(px, py)
            ox -= m * px / n
            oy -= m * py / n
            mx = max(mx, m)
        if cfg.use_max:
            n = math.hypot(ox, oy)
            if n > 1e-9:
                ox, oy = ox * mx / n, oy * mx / n
        vx += cfg.g_obs * ox
        vy += cfg.g_obs * oy
        # noise: persistent random unit vector (escapes symmetric minima)
        if self.t >= self.noise_t or math.isinf(self.noise_t):
            a = self.rng.uniform(-math.pi, math.pi)
            self.noise = (math.cos(a), math.sin(a))
            self.noise_t = self.t + cfg.persistence
        vx += cfg.g_noise * self.noise[0]
        vy += cfg.g_noise * self.noise[1]
        e = math.atan2(vy, vx)
        u = cfg.u_max * min(math.hypot(vx, vy), 1.0) * max(math.cos(e), 0.0)
        w = sat(cfg.k_w * e, cfg.w_max)
        return u, w, SchemaDiag(vx, vy, f, rho)
