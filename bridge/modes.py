"""Operating modes and goal bookkeeping (pure logic; time passed in, simulated seconds).

idle -> navigating (goal) | teleop (vel) ; any -> stopped (stop, or bumper/stall contact) ;
any -> estop (latched until clear) ; navigating -> paused (link lost, ``on_link_loss="resume"``)
-> navigating (link back, same odometry) | idle (not back within ``resume_within``: link_lost;
odometry reset across the reconnect: odometry_reset). The output is a velocity *target*; limits
are applied afterwards by the loop. While a bumper is pressed only motion away from it is
accepted; while the motors report a stall no motion is accepted (§4.1 stall/bumper flags).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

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
    travelled: float = 0.0  # m of odometry path since the goal started
    last_pose: tuple[float, float] | None = None
    odom_error: float = 0.0  # fraction of ``travelled``

    @property
    def radius(self) -> float:
        """Acceptance radius: the tolerance, widened with the distance travelled to absorb
        odometric error (paper Sec. V, Fig. 10: "radius defined as a function of the distance
        traveled")."""
        return max(self.tolerance, self.odom_error * self.travelled)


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
    contact_timeout: float = 2.0  # s of front bumper/stall contact before a goal is "blocked"
    odom_error: float = 0.0  # acceptance radius grows by this fraction of the path travelled
    on_link_loss: Literal["end", "resume"] = "end"
    resume_within: float = 30.0  # s a paused goal waits for the link
    mode: Mode = "idle"
    detail: str = ""  # why the current mode was entered
    goal: Goal | None = None
    last_result: Result | None = None
    goal_distance: float | None = None
    nav_pose: tuple[float, float, float] | None = None  # pose the navigator used last
    _teleop: tuple[float, float] = (0.0, 0.0)
    _teleop_t: float = -math.inf
    _pending_stop: bool = False
    _pending_estop: bool = False
    _contact: tuple[bool, bool, bool] = (False, False, False)  # front, rear, stall
    _contact_since: float | None = None
    _paused_since: float | None = None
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
        blocked = self._blocked(1.0)
        if blocked:
            return Decision(False, reason=blocked)
        if self.goal is not None:
            self._end_goal("preempted", now, "replaced by a new goal")
        gid = f"g{next(self._ids)}"
        tol = tolerance or self.default_tolerance
        self.goal = Goal(gid, x, y, tol, now, odom_error=self.odom_error)
        self.goal_distance = None
        self.navigator.reset()
        self._contact_since = None
        self._set("navigating", f"goal {gid}")
        return Decision(True, id=gid)

    def request_vel(self, v: float, w: float, now: float, link_ok: bool = True) -> Decision:
        if self.mode == "estop":
            return Decision(False, reason="e-stop engaged")
        if not link_ok:
            return Decision(False, reason="robot link is down")
        blocked = self._blocked(v)
        if blocked:
            return Decision(False, reason=blocked)
        if self.goal is not None:
            self._end_goal("cancelled", now, "teleop took over")
        self._teleop, self._teleop_t = (v, w), now
        self._set("teleop", "")
        return Decision(True)

    def request_stop(self, now: float) -> None:
        if self.goal is not None:
            self._end_goal("cancelled", now, "stop requested")
        if self.mode != "estop":
            self._set("stopped", "stop requested")
        self._pending_stop = True

    def engage_estop(self, now: float) -> None:
        if self.goal is not None:
            self._end_goal("estop", now, "e-stop engaged")
        self._set("estop", "e-stop engaged")
        self._pending_estop = True

    def clear_estop(self) -> None:
        if self.mode == "estop":
            self._set("idle", "e-stop cleared")

    def sense_contact(self, front: bool, rear: bool, stall: bool, now: float) -> None:
        """Stop motion that pushes into a pressed bumper or stalls the motors."""
        self._contact = (front, rear, stall)
        if self.mode == "teleop":
            why = self._blocked(self._teleop[0])
            if why:
                self._set("stopped", why)
                self._pending_stop = True
        elif self.mode == "navigating":
            # forward motion is suppressed in step(); the navigator may turn away for a while
            if not (front or stall):
                self._contact_since = None
            elif self._contact_since is None:
                self._contact_since = now
            elif now - self._contact_since > self.contact_timeout:
                why = self._blocked(1.0) or "contact"
                self._end_goal("blocked", now, f"{why} for {self.contact_timeout:g} s")
                self._set("stopped", why)
                self._pending_stop = True

    def _blocked(self, v: float) -> str | None:
        front, rear, stall = self._contact
        if stall:
            return "motor stall"
        if front and v > 0:
            return "front bumper pressed"
        if rear and v < 0:
            return "rear bumper pressed"
        return None

    def _set(self, mode: Mode, detail: str) -> None:
        self.mode, self.detail = mode, detail

    def link_lost(self, now: float, reason: str = "robot link lost") -> None:
        """Stop commanding. A goal is paused (``on_link_loss="resume"``) or ended (link_lost)."""
        if self.goal is not None and self.on_link_loss == "resume":
            if self._paused_since is None:
                self._paused_since = now
                self._set(
                    "paused",
                    f"goal {self.goal.id} paused: {reason}; resumes if the link is back "
                    f"within {self.resume_within:g} s",
                )
            return
        if self.goal is not None:
            self._end_goal("link_lost", now, reason)
        if self.mode in ("navigating", "teleop"):
            self._set("idle", reason)

    def check_pause(self, now: float) -> None:
        """End a paused goal whose link did not come back within ``resume_within``."""
        if self._paused_since is not None and now - self._paused_since > self.resume_within:
            self._end_goal("link_lost", now, f"link not back within {self.resume_within:g} s")
            self._set("idle", "robot link lost")

    def link_restored(self, now: float, odometry_reset: str | None) -> None:
        """First SIP after a reconnect: resume a paused goal, or end it if the odometry it was
        set in no longer holds (robot power-cycled / replaced: ``odometry_reset`` says why)."""
        g, since = self.goal, self._paused_since
        if g is None or since is None:
            return
        if odometry_reset:
            self._end_goal("odometry_reset", now, odometry_reset)
            self._set("idle", f"goal {g.id} ended: {odometry_reset}")
            return
        self._paused_since = None
        g.started += now - since  # the pause does not count against goal_timeout
        g.last_pose = None  # no path "travelled" across the outage
        self._contact_since = None  # the navigator keeps its state: same odometry frame
        self._set("navigating", f"goal {g.id} resumed after {now - since:.1f} s")

    # --- per cycle --------------------------------------------------------------------------

    def step(
        self, now: float, dt: float, pose: tuple[float, float, float], ranges: np.ndarray
    ) -> Output:
        out = Output(0.0, 0.0, motion=False)
        out.send_stop, self._pending_stop = self._pending_stop, False
        out.send_estop, self._pending_estop = self._pending_estop, False
        if self.mode == "teleop":
            if now - self._teleop_t > self.deadman:
                self._set("idle", "teleop dead-man")  # no fresh command
            else:
                out.v, out.w = self._teleop
                out.motion = True
        elif self.mode == "navigating" and self.goal is not None:
            g = self.goal
            if g.last_pose is not None:
                g.travelled += math.hypot(pose[0] - g.last_pose[0], pose[1] - g.last_pose[1])
            g.last_pose = (pose[0], pose[1])
            u, w, diag = self.navigator.step(ranges.tolist(), pose, (g.x, g.y), dt)
            # judge arrival with the pose the navigator steers by (it may correct the
            # odometry heading), falling back to raw odometry
            npose = getattr(diag, "pose", None) or pose
            self.nav_pose = (float(npose[0]), float(npose[1]), float(npose[2]))
            dist = math.hypot(g.x - npose[0], g.y - npose[1])
            self.goal_distance = dist
            if dist <= g.radius:
                self._end_goal("reached", now)
                self._set("idle", f"goal {g.id} reached")
            elif now - g.started > self.goal_timeout:
                self._end_goal("unreachable", now, f"not reached within {self.goal_timeout:g} s")
                self._set("idle", f"goal {g.id} unreachable")
            else:
                if self._blocked(float(u)):
                    u = 0.0  # never push into a pressed front bumper / against a stall
                out.v, out.w, out.motion = float(u), float(w), True
                out.nav_diag, out.nav_u, out.nav_w = diag, float(u), float(w)
        return out

    def _end_goal(self, outcome: GoalOutcome, now: float, detail: str = "") -> None:
        g = self.goal
        if g is None:
            return
        self.last_result = Result(g.id, outcome, now, self.goal_distance, detail)
        self.goal = None
        self._paused_since = None
