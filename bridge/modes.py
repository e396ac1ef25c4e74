"""Operating modes and goal bookkeeping (pure logic; time passed in, simulated seconds).

idle -> navigating (goal) | teleop (vel) ; any -> stopped (stop, or bumper/stall contact) ;
any -> estop (latched until clear) ; navigating -> paused (link lost, ``on_link_loss="resume"``)
-> navigating (link back, same odometry) | idle (not back within ``resume_within``: link_lost;
odometry reset across the reconnect: odometry_reset). The output is a velocity *target*; limits
are applied afterwards by the loop. While a bumper is pressed only motion away from it is
accepted; while the motors report a stall no motion is accepted (§4.1 stall/bumper flags).

A goal ends by ``control.outcome.judge_arrival`` on the navigator's pose estimate and its
covariance (``StepDiagnostics.pose``/``pose_cov``): ``reached`` only when the estimate is within
the requested tolerance and its uncertainty supports it, else ``reached_uncertain`` with the
estimated error; the lab harness scores runs with the same rule. Every outcome and every
pause/resume is logged at INFO.
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from control.navigator import Navigator, PoseEstimate, StepDiagnostics
from control.outcome import ArrivalConfig, ArrivalJudgement, acceptance_radius, judge_arrival

from .messages import GoalOutcome, Mode

log = logging.getLogger(__name__)


@dataclass
class Goal:
    id: str
    x: float
    y: float
    tolerance: float
    started: float
    travelled: float = 0.0  # m of odometry path since the goal started
    last_pose: tuple[float, float] | None = None
    arrival: ArrivalConfig = field(default_factory=ArrivalConfig)

    @property
    def radius(self) -> float:
        """Acceptance radius in force: the tolerance; widened with the distance travelled only
        when opted in (paper Sec. V, Fig. 10, ``ArrivalConfig.grow_with_path``)."""
        return acceptance_radius(self.tolerance, self.travelled, self.arrival)


@dataclass
class Result:
    id: str
    outcome: GoalOutcome
    t: float
    distance: float | None
    detail: str = ""
    sigma: float | None = None  # m, position sd of the estimate at arrival (None: unknown)
    error_bound: float | None = None  # m, distance + k_sigma x sigma
    radius: float | None = None  # m, acceptance radius in force at the end


@dataclass
class Decision:
    accepted: bool
    id: str | None = None
    reason: str | None = None
    tolerance: float | None = None  # accepted: the tolerance and radius in force
    radius: float | None = None


@dataclass
class Output:
    """What the loop should do this cycle."""

    v: float
    w: float
    motion: bool  # False: no active motion (hold zero, keep-alive only)
    send_stop: bool = False  # one-shot STOP command
    send_estop: bool = False  # one-shot ESTOP command
    nav_diag: StepDiagnostics | None = None  # the fused navigator's, else None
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
    arrival: ArrivalConfig = field(default_factory=ArrivalConfig)  # when a goal is reached
    on_link_loss: Literal["end", "resume"] = "end"
    resume_within: float = 30.0  # s a paused goal waits for the link
    mode: Mode = "idle"
    detail: str = ""  # why the current mode was entered
    goal: Goal | None = None
    last_result: Result | None = None
    goal_distance: float | None = None
    nav_pose: tuple[float, float, float] | None = None  # pose the navigator used last
    nav_cov: tuple[tuple[float, ...], ...] | None = None  # ... and its 3x3 covariance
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
        self.goal = Goal(gid, x, y, tol, now, arrival=self.arrival)
        self.goal_distance = None
        self.nav_pose = self.nav_cov = None
        self.navigator.new_goal()  # the pose estimate carries on (same odometry frame)
        self._contact_since = None
        self._set("navigating", f"goal {gid}")
        return Decision(True, id=gid, tolerance=tol, radius=self.goal.radius)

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

    def engage_estop(self, now: float, detail: str = "e-stop engaged") -> None:
        if self.goal is not None:
            self._end_goal("estop", now, "e-stop engaged")
        self._set("estop", detail)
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
                log.info("%s", self.detail)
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
        if odometry_reset:
            self.navigator.reset()  # a new odometry frame: the pose estimate starts over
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
        log.info("%s", self.detail)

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
            # judge arrival with the pose estimate the navigator steers by and its
            # covariance; a navigator without them falls back to raw odometry with unknown
            # uncertainty, so its goals end reached_uncertain at best
            fused = diag if isinstance(diag, StepDiagnostics) else None  # fast path
            est = fused or (diag if isinstance(diag, PoseEstimate) else None)
            npose = est.pose if est is not None else pose
            cov = est.pose_cov if est is not None else None
            self.nav_pose = (float(npose[0]), float(npose[1]), float(npose[2]))
            self.nav_cov = cov
            dist = math.hypot(g.x - npose[0], g.y - npose[1])
            self.goal_distance = dist
            j = judge_arrival(dist, cov, g.tolerance, g.travelled, self.arrival)
            if j is not None:
                self._end_goal(j.outcome, now, _arrival_text(j, g.tolerance), j)
                self._set("idle", f"goal {g.id} {j.outcome}")
            elif now - g.started > self.goal_timeout:
                self._end_goal("unreachable", now, f"not reached within {self.goal_timeout:g} s")
                self._set("idle", f"goal {g.id} unreachable")
            else:
                if self._blocked(float(u)):
                    u = 0.0  # never push into a pressed front bumper / against a stall
                out.v, out.w, out.motion = float(u), float(w), True
                out.nav_diag, out.nav_u, out.nav_w = fused, float(u), float(w)
            return out
        # between goals the navigator keeps its pose estimate current (same odometry frame)
        self.navigator.track(ranges.tolist(), pose, dt)
        return out

    def _end_goal(
        self,
        outcome: GoalOutcome,
        now: float,
        detail: str = "",
        judgement: ArrivalJudgement | None = None,
    ) -> None:
        g = self.goal
        if g is None:
            return
        res = Result(g.id, outcome, now, self.goal_distance, detail, radius=g.radius)
        if judgement is not None and math.isfinite(judgement.sigma):
            res.sigma, res.error_bound = judgement.sigma, judgement.error_bound
        self.last_result = res
        self.goal = None
        self._paused_since = None
        where = ""
        if judgement is None and self.goal_distance is not None:
            where = f" ({self.goal_distance:.2f} m from the goal by the estimate)"
        log.info("goal %s %s: %s%s", g.id, outcome, detail or "-", where)


def _arrival_text(j: ArrivalJudgement, tolerance: float) -> str:
    """Why an arrival is (or is not) trusted, for the result's detail and the log."""
    head = f"estimate {j.distance:.3f} m from the goal"
    grown = f" (grown from {tolerance:g} m with the path)" if j.radius > tolerance else ""
    if not math.isfinite(j.sigma):
        return f"{head}; its uncertainty is unknown (the navigator reports no covariance)"
    err = f"sigma {j.sigma:.3f} m, error bound {j.error_bound:.3f} m"
    if j.outcome == "reached":
        return f"{head}, {err} <= radius {j.radius:.3f} m{grown}"
    return f"{head}, but {err} > radius {j.radius:.3f} m{grown}: the robot may be that far off"
