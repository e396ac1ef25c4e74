"""The planned navigator: a sonar map and a global planner over the paper's fused controllers
(docs/planning.md).

``PlannedNavigator`` wraps a ``FusedNavigator``. Each step it

1. takes the pose estimate: the fused navigator's own (odometry with its wall corrections,
   predicted over the new odometry increment) or, with a given map, Monte Carlo localisation
   (``control.mcl``) in the map frame;
2. folds the sonar sweep into the online occupancy grid (``control.occupancy``) at that pose;
3. replans when due (``control.planner``) on the online grid, plus the given map if any;
4. hands the waypoint (about ``lookahead`` along the path, in line of sight) to the fused
   navigator as its goal, expressed in the fused navigator's frame: GS seeks it; the fuzzy
   covariances, supervisor, CN/WF, OA, DIFs and safety governor are the paper's, unchanged.

The step signature and diagnostics are the fused navigator's; ``PlannedDiagnostics`` adds
``path`` (world points), ``waypoint`` and ``localizer`` and carries the planned navigator's
pose estimate in ``pose``/``pose_cov`` (the MCL one when a map is given) and the distance to the
real goal in ``goal_distance``. ``make_navigator(mode, ...)`` picks ``paper`` (the reactive
fused navigator) or ``planned``. Pure: no I/O; the optional ``timer`` only measures cost.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from protocol.angles import wrap_angle

from .controllers import Point, Pose
from .localization import OdometryCalibration
from .mcl import LikelihoodField, MclConfig, SonarMCL
from .navigator import FusedNavigator, NavigatorConfig, StepDiagnostics
from .occupancy import GridConfig, OccupancyGrid
from .perception import SonarPoseLike
from .planner import PlannerConfig, Replanner
from .sonar_beam import beam_model

NavMode = Literal["paper", "planned"]
NAV_MODES: tuple[str, ...] = ("paper", "planned")
Cov3 = tuple[tuple[float, float, float], ...]


class MapLike(Protocol):
    """What a given map must offer: walls (m) and scan points (m) in the map frame, e.g.
    ``control.mapfile.MapData`` or ``sim_firmware.world.World``-derived data."""

    @property
    def segments(self) -> Any: ...


@dataclass(frozen=True)
class PlannedConfig:
    grid: GridConfig = field(default_factory=GridConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    mcl: MclConfig = field(default_factory=MclConfig)
    mcl_seed: int = 0
    # GS gain while seeking the path's waypoints (None: the navigator's own, GoalGains.k_rho).
    # Waypoints are the path's corners, next to walls: the faster law the paper mode uses to
    # close the last centimetres (k_rho 5) took the robot into corners in 5 of 360 runs
    # (control/README.md, round 8), so here GS keeps the gain of round 1.
    waypoint_k_rho: float | None = 3.0
    # A single-ray ring (``ray``) places each echo on the surface itself, where a lobe's arc
    # smears a wall towards the robot (docs/planning.md, "Planner"): the planner's lethal
    # margin (PlannerConfig.lethal, below the robot radius to pass doors narrowed by the
    # smear) is raised to this for such a ring, so its paths keep the body off the walls
    # (None: PlannerConfig.lethal for every model; control/README, twentieth round)
    sharp_lethal: float | None = 0.3


@dataclass(slots=True)
class PlannedDiagnostics(StepDiagnostics):
    path: list[Point] = field(default_factory=list)  # planned path (estimate frame), may be []
    waypoint: Point = (0.0, 0.0)  # the goal GS seeks (estimate frame)
    localizer: str = "odometry"  # "odometry" (fused navigator's corrections) or "mcl"
    replanned: bool = False
    cost: float = 0.0  # s, mapping + planning + MCL this step (only with a timer)


def _compose_delta(base: Pose, odom_from: Pose, odom_to: Pose) -> Pose:
    """``base`` moved by the odometry increment odom_from -> odom_to (in the robot frame)."""
    c, s = math.cos(odom_from[2]), math.sin(odom_from[2])
    dx, dy = odom_to[0] - odom_from[0], odom_to[1] - odom_from[1]
    fx, fy = c * dx + s * dy, -s * dx + c * dy  # increment in the old robot frame
    cb, sb = math.cos(base[2]), math.sin(base[2])
    dth = wrap_angle(odom_to[2] - odom_from[2])
    return (base[0] + cb * fx - sb * fy, base[1] + sb * fx + cb * fy, base[2] + dth)


def map_arrays(m: MapLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(segments (N, 4), points (M, 2)) in metres from a map object."""
    seg = np.asarray(m.segments, dtype=np.float64).reshape(-1, 4)
    pts = np.asarray(getattr(m, "points", ()), dtype=np.float64).reshape(-1, 2)
    return seg, pts


class PlannedNavigator:
    """Online grid + planner (+ MCL on a given map) over a ``FusedNavigator``."""

    def __init__(
        self,
        config: NavigatorConfig | None = None,
        *,
        sonar_poses: Sequence[SonarPoseLike],
        planned: PlannedConfig | None = None,
        map_data: MapLike | None = None,
        initial_pose: Pose | None = None,
        timer: Callable[[], float] | None = None,
    ) -> None:
        self.cfg = planned or PlannedConfig()
        self.nav_cfg = config or NavigatorConfig()
        inner_cfg = self.nav_cfg
        if self.cfg.waypoint_k_rho is not None:
            gs = replace(inner_cfg.goal, k_rho=self.cfg.waypoint_k_rho)
            inner_cfg = replace(inner_cfg, goal=gs)
        self.inner = FusedNavigator(inner_cfg, sonar_poses=sonar_poses)
        self._poses = tuple(sonar_poses)
        planner = self.cfg.planner
        sharp = self.cfg.sharp_lethal
        if sharp is not None and beam_model(self.nav_cfg.sonar_model).half_angle == 0.0:
            planner = replace(planner, lethal=max(planner.lethal, sharp))
        self.replanner = Replanner(planner)
        self.timer = timer
        self.mcl: SonarMCL | None = None
        self._map_seg: NDArray[np.float64] | None = None
        if map_data is not None:
            seg, pts = map_arrays(map_data)
            self._map_seg = np.r_[seg, np.c_[pts, pts]] if pts.size else seg
            lf = LikelihoodField(seg, pts, self.cfg.mcl.field_cell, self.cfg.mcl.field_max)
            self.mcl = SonarMCL(
                lf, sonar_poses, self.nav_cfg.sonar_model, self.cfg.mcl, seed=self.cfg.mcl_seed
            )
        self.initial_pose = initial_pose
        self._initial_sigma: tuple[float, float, float] | None = None
        self._localised = False  # MCL has had sonar data since it was last seeded
        self.reset()

    # ------------------------------------------------------------------ lifecycle
    def reset(self) -> None:
        """A new odometry frame (robot reset or replaced): the controllers, the plan and the
        online grid (built in the old frame) start over. On a map, MCL's pose is in the map's
        frame, which the reset does not move: once MCL has seen sonar data it is re-seeded
        around its own estimate (the robot most likely stood still while the link was down;
        ``MclConfig.init_sigma`` covers a push), not back at the initial pose."""
        keep = self.mcl.estimate()[0] if self.mcl is not None and self._localised else None
        self.inner.reset()
        self.replanner.reset()
        self._inner_pose: Pose | None = None
        self._odom: Pose | None = None
        self._grid_centre: tuple[float, float] | None = None
        self.grid: OccupancyGrid | None = None
        self.map_grid: OccupancyGrid | None = None
        if keep is not None:
            self.set_initial_pose(keep)
        elif self.mcl is not None and self.initial_pose is not None:
            self.mcl.init(self.initial_pose, self._initial_sigma)

    def new_goal(self) -> None:
        """A new goal in the same frame: the plan and the controllers start over; the grid,
        MCL and the pose estimate carry on."""
        self.inner.new_goal()
        self.replanner.reset()

    def learned_odometry(self) -> OdometryCalibration:
        """The odometry errors the fused navigator's pose estimate has learned."""
        return self.inner.learned_odometry()

    def track(self, ranges: Sequence[float], pose: Pose, dt: float) -> Pose:
        """Between goals: keep the pose estimate, MCL and the grid current (no command)."""
        odom = (float(pose[0]), float(pose[1]), float(pose[2]))
        self._inner_pose = self.inner.track(ranges, odom, dt)
        self._odom = odom
        est = self._inner_pose
        if self.mcl is not None:
            if self.mcl.n == 0:
                self.mcl.init(self.initial_pose if self.initial_pose is not None else odom)
            self.mcl.update(odom, ranges)
            self._localised = True
            est = self.mcl.estimate()[0]
        self._grids((est[0], est[1]))
        assert self.grid is not None
        if not self.grid.scroll_to(est[0], est[1]) or self.map_grid is None:
            self.grid.update(est, ranges)
        return est

    def set_initial_pose(self, pose: Pose, sigma: tuple[float, float, float] | None = None) -> None:
        """Re-seed MCL (map frame), e.g. from the map's home or a user's initial pose."""
        self.initial_pose, self._initial_sigma = pose, sigma
        self._localised = False
        if self.mcl is not None:
            self.mcl.init(pose, sigma)

    def _grids(self, centre: tuple[float, float]) -> list[OccupancyGrid]:
        if self.grid is None:
            self.grid = OccupancyGrid(self._poses, self.nav_cfg.sonar_model, self.cfg.grid, centre)
            if self._map_seg is not None:
                self.map_grid = OccupancyGrid(
                    self._poses, self.nav_cfg.sonar_model, self.cfg.grid, centre
                )
                self.map_grid.add_segments(self._map_seg)
        return [g for g in (self.map_grid, self.grid) if g is not None]

    # ------------------------------------------------------------------ step
    def step(
        self, ranges: Sequence[float], pose: Pose, goal: Point, dt: float
    ) -> tuple[float, float, PlannedDiagnostics]:
        odom = (float(pose[0]), float(pose[1]), float(pose[2]))
        t0 = self.timer() if self.timer is not None else 0.0
        # 1. the pose estimate in the planning frame, and the fused navigator's predicted pose
        if self._inner_pose is None or self._odom is None:
            inner_pred = odom
        else:
            inner_pred = _compose_delta(self._inner_pose, self._odom, odom)
        cov: Cov3 | None = None
        if self.mcl is not None:
            if self.mcl.n == 0:
                self.mcl.init(self.initial_pose if self.initial_pose is not None else odom)
            self.mcl.update(odom, ranges)
            self._localised = True
            est, cov = self.mcl.estimate()
            loc = "mcl"
        else:
            est = inner_pred
            loc = "odometry"
        # 2. mapping
        grids = self._grids((est[0], est[1]))
        assert self.grid is not None
        if self.grid.scroll_to(est[0], est[1]) and self.map_grid is not None:
            self.map_grid.scroll_to(est[0], est[1])
            self.map_grid.log_odds[:] = 0.0
            assert self._map_seg is not None
            self.map_grid.add_segments(self._map_seg)
        self.grid.update(est, ranges)
        # 3. planning
        plans = self.replanner.plans
        fallback = [self.map_grid] if self.map_grid is not None else None
        wp = self.replanner.step(grids, (est[0], est[1]), goal, dt, fallback)
        cost = (self.timer() - t0) if self.timer is not None else 0.0
        # 4. the waypoint in the fused navigator's frame: same range and bearing from the robot
        dx, dy = wp[0] - est[0], wp[1] - est[1]
        dth = inner_pred[2] - est[2]
        c, s = math.cos(dth), math.sin(dth)
        local_goal = (inner_pred[0] + c * dx - s * dy, inner_pred[1] + s * dx + c * dy)
        u, w, d = self.inner.step(ranges, odom, local_goal, dt)
        self._inner_pose = d.pose
        self._odom = odom
        if self.mcl is None:
            est, cov = d.pose, d.pose_cov
        vals = {f.name: getattr(d, f.name) for f in fields(d)}
        vals["pose"] = est
        vals["pose_cov"] = cov
        vals["goal_distance"] = math.hypot(goal[0] - est[0], goal[1] - est[1])
        diag = PlannedDiagnostics(
            **vals,
            path=self.replanner.path,
            waypoint=wp,
            localizer=loc,
            replanned=self.replanner.plans != plans,
            cost=cost,
        )
        return u, w, diag


def make_navigator(
    mode: str,
    config: NavigatorConfig | None = None,
    *,
    sonar_poses: Sequence[SonarPoseLike],
    planned: PlannedConfig | None = None,
    map_data: MapLike | None = None,
    initial_pose: Pose | None = None,
) -> FusedNavigator | PlannedNavigator:
    """``paper``: the paper's reactive fused navigator; ``planned``: grid + planner (+ MCL
    when ``map_data`` is given) over it."""
    if mode == "paper":
        if map_data is not None:
            raise ValueError("nav.mode 'paper' does not use a map; choose 'planned'")
        return FusedNavigator(config, sonar_poses=sonar_poses)
    if mode == "planned":
        return PlannedNavigator(
            config,
            sonar_poses=sonar_poses,
            planned=planned,
            map_data=map_data,
            initial_pose=initial_pose,
        )
    raise ValueError(f"unknown nav.mode {mode!r}; choose one of {', '.join(NAV_MODES)}")


__all__ = [
    "NAV_MODES",
    "MapLike",
    "NavMode",
    "PlannedConfig",
    "PlannedDiagnostics",
    "PlannedNavigator",
    "make_navigator",
]
