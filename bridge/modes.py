"""Operating modes and goal bookkeeping (pure logic; time passed in, simulated seconds).

idle -> navigating (goal) | teleop (vel) ; any -> stopped (stop) ; any -> estop (latched until
clear). The output is a velocity *target*; limits are applied afterwards by the loop.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .messages import GoalOutcome, Mode


class Navigator(Protocol):
    def step(
        self,
        ranges: Sequence[float],
        pose: tuple[float, float, float],
        goal: tuple[float, float],
        dt: float,
    ) -> tuple[float, float, Any]: ...

    def reset(self) -> None: ...


@dataclass
class Goal:
    id: str
    x: float
    y: float
    tolerance: float
    started: float


@dataclass
class Result:
    id: str
    outcome: GoalOutcome
    t: float
    distance: float | None
    detail: str = ""


@dataclass
class Decision:
    accepted: bool
    id: str | None = None
    reason: str | None = None


@dataclass
class Output:
    """What the loop should do this cycle."""

    v: float
    w: float
    motion: bool  # False: no active motion (hold zero, keep-alive only)
    send_stop: bool = False  # one-shot STOP command
    send_estop: bool = False  # one-shot ESTOP command
    nav_diag: Any = None
    nav_u: float = 0.0
    nav_w: float = 0.0


@dataclass
class ModeMachine:
    navigator: Navigator
    default_tolerance: float
    goal_timeout: float
    deadman: float
    geofence: float = math.inf  # m, radius around the odometry origin
    mode: Mode = "idle"
    goal: Goal | None = None
    last_result: Result | None = None
    goal_distance: float | None = None
    _teleop: tuple[float, float] = (0.0, 0.0)
    _teleop_t: float = -math.inf
    _pending_stop: bool = False
    _pending_estop: bool = False
    _ids: itertools.count[int] = field(default_factory=lambda: itertools.count(1))

    # --- commands -------------------------------------------------------------------------

    def request_goal(
        self, x: float, y: float, tolerance: float | None, now: float, link_ok: bool
    ) -> Decision:
        if self.mode == "estop":
            return Decision(False, reason="e-stop engaged; clear it first")
        if not link_ok:
            return Decision(False, reason="robot link is down")
        if math.hypot(x, y) > self.geofence:
            return Decision(
                False, reason=f"outside the geofence ({self.geofence:g} m around the origin)"
            )
        if self.goal is not None:
            self._end_goal("preempted", now, "replaced by a new goal")
        gid = f"g{next(self._ids)}"
        self.goal = Goal(gid, x, y, tolerance or self.default_tolerance, now)
        self.goal_distance = None
        self.navigator.reset()
        self.mode = "navigating"
        return Decision(True, id=gid)

    def request_vel(self, v: float, w: float, now: float) -> Decision:
        if self.mode == "estop":
            return Decision(False, reason="e-stop engaged")
        if self.goal is not None:
            self._end_goal("cancelled", now, "teleop took over")
        self._teleop, self._teleop_t = (v, w), now
        self.mode = "teleop"
        return Decision(True)

    def request_stop(self, now: float) -> None:
        if self.goal is not None:
            self._end_goal("cancelled", now, "stop requested")
        if self.mode != "estop":
            self.mode = "stopped"
        self._pending_stop = True

    def engage_estop(self, now: float) -> None:
        if self.goal is not None:
            self._end_goal("estop", now, "e-stop engaged")
        self.mode = "estop"
        self._pending_estop = True

    def clear_estop(self) -> None:
        if self.mode == "estop":
            self.mode = "idle"

    def link_lost(self, now: float) -> None:
        """Stop commanding; a goal in progress cannot survive the odometry reset of a reconnect."""
        if self.goal is not None:
            self._end_goal("link_lost", now, "robot link lost")
        if self.mode in ("navigating", "teleop"):
            self.mode = "idle"

    # --- per cycle --------------------------------------------------------------------------

    def step(
        self, now: float, dt: float, pose: tuple[float, float, float], ranges: np.ndarray
    ) -> Output:
        out = Output(0.0, 0.0, motion=False)
        out.send_stop, self._pending_stop = self._pending_stop, False
        out.send_estop, self._pending_estop = self._pending_estop, False
        if self.mode == "teleop":
            if now - self._teleop_t > self.deadman:
                self.mode = "idle"  # dead-man: no fresh command
            else:
                out.v, out.w = self._teleop
                out.motion = True
        elif self.mode == "navigating" and self.goal is not None:
            g = self.goal
            dist = math.hypot(g.x - pose[0], g.y - pose[1])
            self.goal_distance = dist
            if dist <= g.tolerance:
                self._end_goal("reached", now)
                self.mode = "idle"
            elif now - g.started > self.goal_timeout:
                self._end_goal("unreachable", now, f"not reached within {self.goal_timeout:g} s")
                self.mode = "idle"
            else:
                u, w, diag = self.navigator.step(ranges.tolist(), pose, (g.x, g.y), dt)
                out.v, out.w, out.motion = float(u), float(w), True
                out.nav_diag, out.nav_u, out.nav_w = diag, float(u), float(w)
        return out

    def _end_goal(self, outcome: GoalOutcome, now: float, detail: str = "") -> None:
        g = self.goal
        if g is None:
            return
        self.last_result = Result(g.id, outcome, now, self.goal_distance, detail)
        self.goal = None
