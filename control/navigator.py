"""Fused-controller navigator (paper Fig. 7): perception -> 5 controllers -> fuzzy covariances
-> supervisor -> two DIFs (u and w). Pure: no I/O, no clocks; ``dt`` is passed in.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

from protocol.angles import wrap_angle

from .controllers import (
    Controller,
    ControlOutput,
    CorridorController,
    CorridorGains,
    GoalGains,
    GoalSeeker,
    ImpedanceAvoider,
    ImpedanceGains,
    Point,
    Pose,
    WallFollower,
    goal_polar,
    sat,
)
from .diag import ControllerDiag, HeadingFixState
from .dif import InformationFilter
from .fuzzy import PAPER_RULES, FuzzyCovariance, RuleBase
from .localization import HeadingCorrector, HeadingFixConfig, OdometryCalibration
from .memory import DeadEndMemory, MemoryConfig
from .perception import Features, Perception, PerceptionConfig, SonarPoseLike
from .safety import GovernorConfig, SafetyGovernor
from .supervisor import Supervisor, SupervisorConfig

NAMES = ("CN", "WF_L", "WF_R", "GS", "OA")
_GUIDES = ("CN", "WF_L", "WF_R")  # the controllers that follow the environment


@dataclass(frozen=True)
class NavigatorConfig:
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    corridor: CorridorGains = field(default_factory=CorridorGains)
    d_wall: float = 0.7  # m, wall-following distance (docs/control-design.md §1.3)
    goal: GoalGains = field(default_factory=GoalGains)
    impedance: ImpedanceGains = field(default_factory=ImpedanceGains)
    rules: RuleBase = PAPER_RULES
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    q_u: float = math.inf  # DIF prediction variance per step (inf = memoryless)
    q_w: float = math.inf
    u_max: float = 0.3
    w_max: float = 1.0
    heading_fix: HeadingFixConfig = field(default_factory=HeadingFixConfig)
    # the ring's physics (control/sonar_beam.py: cone, ray, polaroid): where echoes come from
    sonar_model: str = "cone"
    memory: MemoryConfig = field(default_factory=MemoryConfig)
    governor: GovernorConfig = field(default_factory=GovernorConfig)  # after the DIFs
    goal_hold_rate: float = 1.0  # m/s, release rate of the goal-direction clearance hold
    # an opening toward the goal appearing (clearance rising through open, after falling below
    # closed) is a navigation-phase change: the supervisor reactivates GS (Sec. IV(c), README)
    goal_open: tuple[float, float] = (1.5, 0.9)  # m (open, closed); open <= 0: off
    goal_keep: float = 1.5  # m: GS is not deactivated while the goal side is this clear
    goal_tolerance: float = 0.03  # m, stop (0, 0) inside this radius; 0 = never stop (README)
    # final approach (extension, docs/control-design.md): inside this radius, with the goal in
    # sight (free range toward it beyond it), GS alone steers; its speed falls with the
    # distance (Sec. III-C), so a robot passing the goal a few cm off turns in instead of
    # being carried on down the corridor by CN/WF. 0 = off (the paper)
    final_approach: float = 0.6  # m
    # stuck escape (extension, README): no progress for stuck_time (a gap narrower than the
    # robot straight ahead: the lateral forces cancel and the speed caps hold u at 0) -> the
    # spot ahead is remembered as a dead end and the robot turns toward the side with more
    # range for escape_time
    stuck_time: float = 3.0  # s (0 = off)
    stuck_dist: float = 0.05  # m, odometric travel below this over stuck_time is no progress
    escape_time: float = 2.0  # s
    escape_w: float = 0.6  # rad/s
    stuck_again: float = 0.5  # m: stuck again this close to the last spot -> a longer turn
    stuck_turns: int = 3  # ... of at most this many escape_times (6 s x 0.6 rad/s: 206 deg)
    # a goal direction that leads into a remembered dead end takes GS out of the fusion
    # while a wall or corridor controller is active (extension, README)
    dead_end_gs_off: bool = True
    controllers: tuple[str, ...] = NAMES

    @classmethod
    def paper(cls) -> NavigatorConfig:
        """The paper's architecture only (Fig. 7): the five controllers, the fuzzy covariances
        (our reconstructed rule base, control/README.md), the supervisor and the two DIFs, on
        raw odometry. Every extension is off: localisation corrections, dead-end memory,
        safety governor, stuck escape, the goal-opening phase trigger and GS keep."""
        return cls(
            heading_fix=HeadingFixConfig(enabled=False, scale_fix=False),
            memory=MemoryConfig(enabled=False),
            governor=GovernorConfig(enabled=False),
            goal_open=(0.0, 0.9),
            goal_keep=0.0,
            stuck_time=0.0,
            dead_end_gs_off=False,
            final_approach=0.0,
        )


@dataclass(slots=True)
class StepDiagnostics:
    controllers: dict[str, ControllerDiag]
    system_energy: float
    phase_change: bool
    features: Features
    goal_distance: float
    u: float = 0.0
    w: float = 0.0
    fused_var_u: float = math.inf
    fused_var_w: float = math.inf
    state: dict[str, bool] = field(default_factory=dict)
    pose: Pose = (0.0, 0.0, 0.0)  # pose used (odometry after heading correction)
    u_fused: float = 0.0  # u before the safety governor
    free_arc: float = math.inf  # m, governor's free arc length (minus stop margin)
    pose_cov: tuple[tuple[float, float, float], ...] | None = None  # 3x3 of pose (x, y, theta)
    heading_fix: HeadingFixState | None = None  # the heading corrections' footing


@runtime_checkable
class PoseEstimate(Protocol):
    """The part of a navigator's diagnostics a goal's arrival is judged by (``StepDiagnostics``
    has it; control/outcome.py)."""

    pose: Pose
    pose_cov: tuple[tuple[float, float, float], ...] | None


class Navigator(Protocol):
    """What the daemon (bridge/modes.py) and the lab harness drive. ``FusedNavigator`` and its
    baselines return ``StepDiagnostics``; other navigators may return their own diagnostics
    (or None), which the daemon then does not read."""

    def step(
        self,
        ranges: Sequence[float],
        pose: Pose,
        goal: tuple[float, float],
        dt: float,
    ) -> tuple[float, float, object]: ...

    def reset(self) -> None:
        """Start over (a new odometry frame)."""

    def new_goal(self) -> None:
        """A new goal in the same odometry frame (a pose estimate carries on)."""

    def track(self, ranges: Sequence[float], odom: Pose, dt: float) -> object:
        """Between goals: keep any pose estimate current."""


def _pair(poses: Sequence[SonarPoseLike], direction: float) -> tuple[int, int] | None:
    """The discs nearest ``direction`` on its left and on its right (within 30 deg)."""
    off = [wrap_angle(p.heading - direction) for p in poses]
    left = [i for i, a in enumerate(off) if 0.0 < a < math.radians(30.0)]
    right = [i for i, a in enumerate(off) if -math.radians(30.0) < a < 0.0]
    if not left or not right:
        return None
    return min(left, key=lambda i: off[i]), max(right, key=lambda i: off[i])


class FusedNavigator:
    def __init__(
        self, config: NavigatorConfig | None = None, *, sonar_poses: Sequence[SonarPoseLike]
    ) -> None:
        self.cfg = cfg = config or NavigatorConfig()
        self.perception = Perception(sonar_poses, cfg.perception)
        all_ctrl: dict[str, Controller] = {
            "CN": CorridorController(cfg.corridor),
            "WF_L": WallFollower("L", cfg.corridor, cfg.d_wall),
            "WF_R": WallFollower("R", cfg.corridor, cfg.d_wall),
            "GS": GoalSeeker(cfg.goal),
            "OA": ImpedanceAvoider(self.perception, cfg.impedance),
        }
        self.names = tuple(n for n in NAMES if n in cfg.controllers)
        self.ctrl = {n: all_ctrl[n] for n in self.names}
        self.fuzzy = FuzzyCovariance(cfg.rules)
        self._fuzzy_inputs = tuple(cfg.rules.inputs)
        self.supervisor = Supervisor(self.names, cfg.supervisor)
        # the disc pairs either side of straight ahead and straight behind (distance scale)
        front = _pair(sonar_poses, 0.0)
        if front is None:
            raise ValueError("the sonar ring needs discs either side of straight ahead")
        self._front = front
        self._rear = _pair(sonar_poses, math.pi)

        def off(pair: tuple[int, int] | None, direction: float) -> float:
            if pair is None:
                return 0.0
            return abs(wrap_angle(sonar_poses[pair[0]].heading - direction))

        offsets = (off(self._front, 0.0), off(self._rear, math.pi))
        self.localizer = HeadingCorrector(cfg.heading_fix, sonar_poses, cfg.sonar_model, offsets)
        self.memory = DeadEndMemory(cfg.memory)
        self.safety = SafetyGovernor(self.perception, cfg.governor, cfg.sonar_model)
        self.dif_u = InformationFilter(len(self.names), cfg.q_u)
        self.dif_w = InformationFilter(len(self.names), cfg.q_w)
        self._track: deque[tuple[float, float, float]] = deque()  # (t, x, y) odometry
        self.reset()

    def reset(self) -> None:
        """A new run in a new odometry frame: control state and the pose estimate."""
        self.new_goal()
        self.localizer.reset()

    def new_goal(self) -> None:
        """A new goal in the same odometry frame: controllers, supervisor, filters, escape
        and dead-end memory start over; the pose estimate and its covariance carry on."""
        self.perception.reset()
        for c in self.ctrl.values():
            c.reset()
        self.supervisor.reset()
        self.dif_u.reset()
        self.dif_w.reset()
        self.t = 0.0
        self._d_goal = 0.0
        self._goal_open = True
        self._track.clear()
        self._escape_left = 0.0
        self._escape_side = 1.0
        self._stuck_at: tuple[float, float] | None = None
        self._stuck_count = 0
        self.memory.reset()
        self.safety.reset()

    def step(
        self, ranges: Sequence[float], pose: Pose, goal: Point, dt: float
    ) -> tuple[float, float, StepDiagnostics]:
        cfg = self.cfg
        self.t += dt
        odom = pose
        loc = self.localizer
        pose, f = self._localize(ranges, odom, dt)
        rho, alpha = goal_polar(pose, goal)
        # clearance toward the goal with peak hold (released at goal_hold_rate m/s), so an
        # opening on the goal side stays "seen" while the robot turns into it (PROPOSAL)
        dg = self.perception.clearance_toward(f.r, alpha)
        self.memory.update(pose, f.d_path, dt)
        blocked = bool(self.memory.points) and self.memory.blocks(pose, alpha, rho)
        if blocked:
            dg = self._d_goal = 0.0  # the goal side leads into a known dead end
        self._d_goal = max(dg, self._d_goal - cfg.goal_hold_rate * dt)
        f.d_goal = self._d_goal
        opened = False
        if cfg.goal_open[0] > 0.0:
            if self._goal_open and dg < cfg.goal_open[1]:
                self._goal_open = False
            elif not self._goal_open and dg >= cfg.goal_open[0]:
                self._goal_open = opened = True
        # (plain loops on the per-step path: a comprehension costs a frame each)
        outs: dict[str, ControlOutput] = {}
        energies: dict[str, float] = {}
        for n, ctl in self.ctrl.items():
            outs[n] = o = ctl.compute(f, pose, goal, dt)
            energies[n] = o.energy
        x: dict[str, float] = {}
        for n in self._fuzzy_inputs:
            x[n] = getattr(f, n, 0.0)
        x["rho"], x["alpha"] = rho, alpha
        cov = self.fuzzy.covariance(x)  # Sec. II-B
        ctx = f.in_context  # read only (supervisor, diagnostics)
        keep = ("GS",) if cfg.goal_keep > 0.0 and self._d_goal >= cfg.goal_keep else ()
        sup = self.supervisor.step(energies, ctx, dt, opened, keep)  # Sec. IV
        names = self.names
        active = sup.active
        if blocked and cfg.dead_end_gs_off and any(active.get(n, False) for n in _GUIDES):
            active = {**active, "GS": False}
        act: list[bool] = []
        covs: list[float] = []
        for n in names:
            act.append(active[n])
            covs.append(cov[n])
        u, w = self._combine(outs, covs, act, f)
        if 0.0 < rho < cfg.final_approach and dg >= rho and "GS" in outs:
            u, w = outs["GS"].u, outs["GS"].w
        u = min(max(u, 0.0), cfg.u_max)
        w = sat(w, cfg.w_max)
        if cfg.stuck_time > 0.0:
            w = self._escape(odom, pose, rho, f, w, dt)
        self.safety.observe(f.r, odom, dt)  # raw odometry: locally consistent
        u_fused = u
        u = self.safety.limit(odom, u, w)  # stop within the free arc (control/safety.py)
        w = self.safety.steer(odom, u, w)  # no turning into a surface while stopping
        if cfg.goal_tolerance > 0.0 and rho < cfg.goal_tolerance:
            u = w = 0.0
        per_ctrl: dict[str, ControllerDiag] = {}
        for n in names:
            o, c = outs[n], cov[n]
            per_ctrl[n] = ControllerDiag(o.u, o.w, c, c, active[n], ctx[n], o.energy)
        diag = StepDiagnostics(
            controllers=per_ctrl,
            system_energy=sup.system_energy,
            phase_change=sup.phase_change,
            features=f,
            goal_distance=rho,
            u=u,
            w=w,
            fused_var_u=self.dif_u.variance,
            fused_var_w=self.dif_w.variance,
            state=sup.state,
            pose=pose,
            u_fused=u_fused,
            free_arc=self.safety.free,
            pose_cov=loc.covariance,
            heading_fix=loc.state,
        )
        return u, w, diag

    def _localize(self, ranges: Sequence[float], odom: Pose, dt: float) -> tuple[Pose, Features]:
        """Odometry in, the corrected pose (before this step's wall fix) and the features."""
        loc = self.localizer
        loc.update(odom)
        loc.observe_front(float(ranges[self._front[0]]), float(ranges[self._front[1]]))
        if self._rear is not None:
            loc.observe_rear(float(ranges[self._rear[0]]), float(ranges[self._rear[1]]))
        pose = loc.pose
        f = self.perception.features(ranges, pose[2])
        walls = [(1, f.phi_l)] if f.meas_l else []  # this sweep's walls, not the held ones
        if f.meas_r:
            walls.append((-1, f.phi_r))
        loc.observe_walls(ranges, walls, loc.last_dth / dt if dt > 0.0 else 0.0)
        return pose, f

    def track(self, ranges: Sequence[float], odom: Pose, dt: float) -> Pose:
        """Between goals (idle, teleop, stopped): keep the pose estimate and its covariance
        current, so the next goal starts from them. Returns the corrected pose."""
        return self._localize(ranges, odom, dt)[0]

    def learned_odometry(self) -> OdometryCalibration:
        """The robot's systematic odometry errors as the pose estimate has learned them
        (``HeadingCorrector.learned``): a daemon keeps them for its next start."""
        return self.localizer.learned()

    def _escape(
        self, odom: Pose, pose: Pose, rho: float, f: Features, w: float, dt: float
    ) -> float:
        """Stuck detection and escape turn (see NavigatorConfig.stuck_time); returns w."""
        cfg = self.cfg
        if self._escape_left > 0.5 * dt:  # (half a step: no float residue turns one more)
            self._escape_left -= dt
            return cfg.escape_w * self._escape_side
        tr = self._track
        tr.append((self.t, odom[0], odom[1]))
        while self.t - tr[0][0] > cfg.stuck_time + 0.5 * dt:
            tr.popleft()
        if self.t - tr[0][0] < cfg.stuck_time - 0.5 * dt or rho < 2.0 * cfg.goal_tolerance:
            return w
        x0, y0 = odom[0], odom[1]
        if math.hypot(tr[0][1] - x0, tr[0][2] - y0) >= cfg.stuck_dist:  # cheap test first
            return w
        if max(math.hypot(x - x0, y - y0) for _, x, y in tr) >= cfg.stuck_dist:
            return w
        x, y, th = pose
        self.memory.add(x + 0.5 * math.cos(th), y + 0.5 * math.sin(th))  # the spot ahead
        last = self._stuck_at
        if last is not None and math.hypot(x - last[0], y - last[1]) < cfg.stuck_again:
            # stuck here again: turn further (up to stuck_turns x escape_time), the same way
            self._stuck_count = min(self._stuck_count + 1, cfg.stuck_turns - 1)
        else:
            self._stuck_count = 0
            self._escape_side = self.perception.freer_side(f.r)
        self._stuck_at = (x, y)
        self._escape_left = cfg.escape_time * (1 + self._stuck_count)
        tr.clear()
        return cfg.escape_w * self._escape_side

    def _combine(
        self, outs: dict[str, ControlOutput], covs: list[float], act: list[bool], f: Features
    ) -> tuple[float, float]:
        """Behaviour coordination: the two DIFs (Sec. II-A). Baselines override this."""
        zu: list[float] = []
        zw: list[float] = []
        for n in self.names:
            o = outs[n]
            zu.append(o.u)
            zw.append(o.w)
        return self.dif_u.step(zu, covs, act), self.dif_w.step(zw, covs, act)
