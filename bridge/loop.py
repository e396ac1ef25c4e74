"""The daemon: one thread runs link I/O, the fixed-rate control cycle, and telemetry.

Cycle (at ``loop.rate`` Hz on the drift-free, SIP-aligned schedule):
  drain Zenoh requests -> mode machine -> limits (last) -> state reflection / keep-alive -> publish.
All times are simulated seconds from ``ScaledClock``.
"""

from __future__ import annotations

import logging
import math
import platform
import threading
from collections import deque
from dataclasses import dataclass, replace
from importlib import metadata
from typing import Any

from control.navigator import NavigatorConfig
from control.outcome import ArrivalConfig, position_sigma
from control.planned import make_navigator
from protocol import RobotState, commands_si
from protocol.laser import DEFAULT_MOUNT, MAX_RANGE, LaserScan

from .api import EstopRequest, GoalRequest, Request, StopRequest, VelRequest, ZenohApi
from .clock import ScaledClock
from .config import BridgeConfig, NavSection, localization_fields
from .limits import VelocityLimiter
from .link import LASER_END_DEG, LASER_START_DEG, LinkSettings, LinkState, RobotLink
from .messages import (
    SCHEMA_VERSION,
    ControllerMsg,
    ErrorCounters,
    GoalMsg,
    GoalReply,
    GoalResult,
    Info,
    Laser,
    LoopStats,
    Nav,
    Odom,
    RobotIdentity,
    Sonar,
    SonarPoseMsg,
    Status,
    Versions,
)
from .modes import Decision, ModeMachine, Output
from .reflector import Reflector
from .schedule import Schedule
from .sdnotify import Notifier
from .sonar_ring import SonarRing

log = logging.getLogger(__name__)

SIP_PERIOD = 0.1  # s, ARCOS/MobileSim default SIP cycle (§2.5)
SIP_LEAD = 0.002  # s, fixed schedule: tick this long after the (phase-locked) SIP arrival
SIP_FALLBACK = 0.005  # s, SIP-triggered: wait this long for a late SIP before ticking without it
GAP_WINDOW = 30  # SIP intervals used to spot a time-scale mismatch


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "unknown"


def navigator_config(nav: NavSection) -> NavigatorConfig:
    """The daemon's navigator: defaults, with the localisation switches of ``[nav]``."""
    base = NavigatorConfig(sonar_model=nav.sonar_model)
    return replace(base, heading_fix=replace(base.heading_fix, **localization_fields(nav)))


def arrival_config(nav: NavSection) -> ArrivalConfig:
    """When a goal counts as reached (control/outcome.py), from ``[nav]``."""
    return ArrivalConfig(
        approach=nav.approach, k_sigma=nav.k_sigma, grow_with_path=nav.odometry_error
    )


class _NoNavigator:
    """Placeholder until the robot geometry is known (goals are refused while the link is down)."""

    def step(self, ranges: Any, pose: Any, goal: Any, dt: float) -> tuple[float, float, Any]:
        return 0.0, 0.0, None

    def reset(self) -> None:
        pass

    def new_goal(self) -> None:
        pass

    def track(self, ranges: Any, pose: Any, dt: float) -> Any:
        return pose


@dataclass
class LoopCounters:
    cycles: int = 0
    late_sips: int = 0
    rate_hz: float = 0.0
    sip_age: float = 0.0  # s, mean age of the newest SIP when the cycle runs


class Daemon:
    def __init__(
        self, cfg: BridgeConfig, notifier: Notifier | None = None, clock: ScaledClock | None = None
    ) -> None:
        self.cfg = cfg
        self.clock = clock or ScaledClock(cfg.loop.time_scale)
        self.notifier = notifier or Notifier()
        self.prefix = cfg.key_prefix
        self.stop_event = threading.Event()
        lim = cfg.limits
        self.limiter = VelocityLimiter(lim.max_v, lim.max_w, lim.accel, lim.rot_accel)
        self.reflector = Reflector(cfg.link.refresh)
        self.machine = ModeMachine(
            navigator=_NoNavigator(),
            default_tolerance=cfg.nav.tolerance,
            goal_timeout=cfg.nav.goal_timeout,
            deadman=cfg.teleop.deadman,
            geofence=cfg.nav.geofence,
            contact_timeout=cfg.nav.contact_timeout,
            arrival=arrival_config(cfg.nav),
            on_link_loss=cfg.nav.on_link_loss,
            resume_within=cfg.nav.resume_within,
        )
        self.nav_config = navigator_config(cfg.nav)
        self.period = 1.0 / cfg.loop.rate
        # stop commanding motion once the newest SIP is this old (§2.4); loss at sip_timeout
        self._stale_after = min(0.5, cfg.link.sip_timeout / 2)
        # SIP-triggered (default): the tick runs as soon as the SIP is read, the schedule only
        # fires when the SIP is late by more than the lead. Above the SIP rate a smaller lead keeps
        # the SIP-triggered tick close to its slot (period error ~ lead).
        self._sip_trigger = cfg.loop.sip_trigger
        lead = min(SIP_FALLBACK, self.period / 20) if self._sip_trigger else SIP_LEAD
        self.schedule = Schedule(self.period, lead=lead)
        self.counters = LoopCounters()
        self.robot: RobotState | None = None
        self.ring: SonarRing | None = None
        self._sip_t = -math.inf
        self._fresh_sip = False
        self._nav_geometry: str | None = None
        self._gaps: deque[float] = deque(maxlen=GAP_WINDOW)  # recent SIP intervals
        self._scale_warned = False
        # odometry continuity across a reconnect (a paused goal resumes only if it holds)
        self._last_pose: tuple[float, float, float] | None = None
        self._before_loss: tuple[tuple[float, float, float] | None, str, bool] | None = None
        self._await_restore = False
        r, lk = cfg.robot, cfg.link
        self.link = RobotLink(
            LinkSettings(
                url=r.port,
                baud=r.baud,
                switch_baud=r.switch_baud,
                enable_motors=r.enable_motors,
                sonar=r.sonar,
                handshake_timeout=lk.handshake_timeout,
                sip_timeout=lk.sip_timeout,
                reconnect_min=lk.reconnect_min,
                reconnect_max=lk.reconnect_max,
                model=r.model,
            ),
            self.clock,
            on_sip=self._on_sip,
            on_state=self._on_link_state,
        )
        self.link.on_laser = self._on_laser
        self.api: ZenohApi | None = None
        self._last_out = Output(0.0, 0.0, motion=False)

    # --- link callbacks ---------------------------------------------------------------------

    def _sip_period(self) -> float:
        cfg = self.link.robot_config
        if cfg is not None and cfg.sip_cycle and cfg.sip_cycle >= 20:  # ms; MS may report 10
            return cfg.sip_cycle / 1000.0
        return SIP_PERIOD

    def _on_sip(self, state: RobotState, t: float) -> None:
        period = self._sip_period()
        if self._sip_t > -math.inf:
            gap = t - self._sip_t
            if gap > 1.5 * period:
                self.counters.late_sips += 1
            self._check_time_scale(gap, period)
        self._sip_t = t
        self.robot = state
        self._last_pose = (state.x, state.y, state.theta)
        if self.ring is not None:
            self.ring.update(state.sonar, t)
        self.schedule.align(t)
        self._fresh_sip = True

    def _on_laser(self, scan: LaserScan, t: float) -> None:
        """Publish each whole scan when it arrives (only robots with a laser send them)."""
        if self.api is None or not scan.ranges:
            return
        n = len(scan.ranges)
        span = math.radians(LASER_END_DEG - LASER_START_DEG)
        x, y, heading = DEFAULT_MOUNT
        msg = Laser(
            t=t,
            angle_min=math.radians(LASER_START_DEG),
            angle_increment=span / (n - 1) if n > 1 else 0.0,
            ranges=list(scan.ranges_m()),
            max_range=MAX_RANGE,
            pose=SonarPoseMsg(x=x, y=y, heading=heading),
        )
        self.api.publish("laser", msg)

    def _on_link_state(self, state: LinkState, detail: str) -> None:
        now = self.clock.now()
        if state == "connected":
            params = self.link.params
            assert params is not None
            if self._nav_geometry != params.name:
                self.machine.navigator = make_navigator(
                    self.cfg.nav.mode, self.nav_config, sonar_poses=params.sonars
                )
                self._nav_geometry = params.name
            self.ring = SonarRing(len(params.sonars), params.sonar_max_range)
            self.reflector.reset()
            self.limiter.reset()
            self.robot = None
            self._sip_t = -math.inf
            self._gaps.clear()
            self._await_restore = self._before_loss is not None
        elif state in ("disconnected", "refused"):
            if self._before_loss is None or self.link.reset_notice:
                ident = self.link.identity
                who = f"{ident.name}/{ident.robot_class}/{ident.subclass}" if ident else ""
                self._before_loss = (self._last_pose, who, self.link.reset_notice)
            self.machine.link_lost(now, f"robot link lost ({detail})")
            self.limiter.reset()
            self.robot = None
        self.notifier.status(f"link {state}: {detail}")

    def _odometry_reset(self, st: RobotState) -> str | None:
        """Why the odometry of the first SIP after a reconnect is not the one a paused goal was
        set in (None: continuous). A power-on reset restarts odometry at (0, 0, 0)."""
        assert self._before_loss is not None
        pose, who, reset = self._before_loss
        ident = self.link.identity
        now_who = f"{ident.name}/{ident.robot_class}/{ident.subclass}" if ident else ""
        if reset:
            return "robot controller reset while the link was down (§2.1)"
        if who and now_who != who:
            return f"a different robot answered ({who} -> {now_who})"
        if pose is None:
            return None
        jump = math.hypot(st.x - pose[0], st.y - pose[1])
        at_origin = abs(st.x) < 0.01 and abs(st.y) < 0.01 and abs(st.theta) < 0.01
        if at_origin and math.hypot(pose[0], pose[1]) > 0.05:
            return f"odometry restarted at (0, 0, 0) (was ({pose[0]:.2f}, {pose[1]:.2f}))"
        if jump > self.cfg.nav.resume_max_jump:
            return f"odometry jumped {jump:.2f} m across the reconnect"
        return None

    def _check_time_scale(self, gap: float, period: float) -> None:
        """Warn once if SIPs arrive at a steadily wrong rate: daemon and robot/emulator
        probably run with different --time-scale values."""
        self._gaps.append(gap)
        if self._scale_warned or len(self._gaps) < GAP_WINDOW:
            return
        ratio = sorted(self._gaps)[len(self._gaps) // 2] / period
        if not 0.7 < ratio < 1.4:
            self._scale_warned = True
            log.warning(
                "SIPs arrive every %.3f s (daemon time) instead of %.3f s: does --time-scale %g "
                "match the robot/emulator?",
                ratio * period,
                period,
                self.clock.scale,
            )

    # --- requests -----------------------------------------------------------------------------

    def _handle(self, req: Request, now: float) -> None:
        m = self.machine
        if isinstance(req, GoalRequest):
            c = req.cmd
            d = m.request_goal(
                c.x, c.y, c.tolerance, now, self.link.connected and self.robot is not None
            )
            a = m.arrival
            if d.accepted:
                grow = f", growing by {a.grow_with_path:g} x path" if a.grow_with_path else ""
                log.info(
                    "goal %s accepted: (%.2f, %.2f), tolerance %.3f m, radius %.3f m%s",
                    d.id,
                    c.x,
                    c.y,
                    d.tolerance,
                    d.radius,
                    grow,
                )
            else:
                log.info("goal (%.2f, %.2f) rejected: %s", c.x, c.y, d.reason)
            if req.query is not None and self.api is not None:
                self.api.reply_goal(req.query, self.goal_reply(d))
        elif isinstance(req, VelRequest):
            d = m.request_vel(req.cmd.v, req.cmd.w, now, self.link.connected)
            if not d.accepted:
                log.debug("teleop refused: %s", d.reason)
        elif isinstance(req, StopRequest):
            log.info("stop requested")
            m.request_stop(now)
        elif isinstance(req, EstopRequest):
            if req.engage:
                log.warning("e-stop engaged")
                m.engage_estop(now)
            else:
                log.warning("e-stop cleared")
                m.clear_estop()

    def goal_reply(self, d: Decision) -> GoalReply:
        """The answer on ``<p>/goal``: an accepted goal states the acceptance rule in force."""
        if not d.accepted:
            return GoalReply(accepted=False, id=d.id, reason=d.reason)
        a = self.machine.arrival
        return GoalReply(
            accepted=True,
            id=d.id,
            tolerance=d.tolerance,
            radius=d.radius,
            radius_growth=a.grow_with_path,
            k_sigma=a.k_sigma,
        )

    # --- the cycle ----------------------------------------------------------------------------

    def cycle(self, now: float, dt: float) -> None:
        if self._fresh_sip:  # sensor-to-command latency of this cycle (EMA)
            age = now - self._sip_t
            c = self.counters
            c.sip_age = age if c.sip_age == 0.0 else 0.9 * c.sip_age + 0.1 * age
            self._fresh_sip = False
        m = self.machine
        if self._await_restore and self.link.connected and self.robot is not None:
            self._await_restore = False
            m.link_restored(now, self._odometry_reset(self.robot))
            self._before_loss = None
        elif self.link.connected and self.robot is not None:
            self._before_loss = None
        m.check_pause(now)
        if self.api is not None:
            for req in self.api.drain():
                self._handle(req, now)
        fresh = now - self.link.last_sip <= self._stale_after
        if self.link.connected and self.robot is not None and self.ring is not None and fresh:
            st = self.robot
            m.sense_contact(
                st.bumpers_front != 0, st.bumpers_rear != 0, st.stall_left or st.stall_right, now
            )
            out = m.step(now, dt, (st.x, st.y, st.theta), self.ring.ranges)
            if out.motion:
                v, w = self.limiter.apply(out.v, out.w, dt)  # limits applied last
            elif m.mode in ("stopped", "estop"):
                self.limiter.reset()
                v = w = 0.0
            else:
                v, w = self.limiter.apply(0.0, 0.0, dt)
            if out.send_estop:
                self.link.send(commands_si.estop())
            if out.send_stop:
                self.link.send(commands_si.stop())
            for cmd in self.reflector.cycle(v, w, out.motion, now):
                if not self.link.send(cmd):
                    break
            self._last_out = out
        else:
            # no link, or SIPs stale (loss not yet declared): hold zero, keep-alive only
            self.limiter.reset()
            if self.link.connected:
                for cmd in self.reflector.cycle(0.0, 0.0, False, now):
                    self.link.send(cmd)
            self._last_out = Output(0.0, 0.0, motion=False)
        self._publish(now)

    def _publish(self, now: float) -> None:
        api = self.api
        if api is None:
            return
        st, ring, params = self.robot, self.ring, self.link.params
        if self.link.connected and st is not None:
            api.publish(
                "odom",
                Odom(t=self._sip_t, x=st.x, y=st.y, theta=st.theta, v=st.v, w=st.w),
                attachment=f"t_sip={self.link.sip_wall:.6f}",  # CLOCK_MONOTONIC SIP arrival
            )
            if ring is not None and params is not None:
                api.publish(
                    "sonar",
                    Sonar(
                        t=self._sip_t,
                        ranges=[float(r) for r in ring.ranges],
                        stamps=[float(s) if math.isfinite(s) else -1.0 for s in ring.stamps],
                        max_range=ring.max_range,
                        poses=[
                            SonarPoseMsg(x=p.x, y=p.y, heading=p.heading) for p in params.sonars
                        ],
                    ),
                )
        api.publish("status", self.status(now))
        api.publish("nav", self.nav(now))

    def status(self, now: float) -> Status:
        st, lk = self.robot, self.link
        ident = lk.identity
        c = lk.counters
        return Status(
            t=now,
            link=lk.state,
            link_detail=lk.detail,
            robot=RobotIdentity(
                name=ident.name, robot_class=ident.robot_class, subclass=ident.subclass
            )
            if ident
            else None,
            motors_enabled=bool(st and st.motors_enabled),
            sonar_enabled=bool(st and st.sonar_enabled),
            battery_v=st.battery_v if st else None,
            stall_left=bool(st and st.stall_left),
            stall_right=bool(st and st.stall_right),
            bumpers_front=st.bumpers_front if st else 0,
            bumpers_rear=st.bumpers_rear if st else 0,
            robot_estop=bool(st and st.estop),
            estop=self.machine.mode == "estop",
            mode=self.machine.mode,
            mode_detail=self.machine.detail,
            loop=LoopStats(
                target_hz=self.cfg.loop.rate,
                rate_hz=self.counters.rate_hz,
                cycles=self.counters.cycles,
                overruns=self.schedule.overruns,
                late_sips=self.counters.late_sips,
                sip_age_ms=1000.0 * self.counters.sip_age,
            ),
            errors=ErrorCounters(
                bad_checksum=c.bad_checksum,
                bad_length=c.bad_length,
                junk_bytes=c.junk_bytes,
                link_losses=c.losses,
                handshake_failures=c.handshake_failures,
                bad_commands=self.api.bad_commands if self.api else 0,
            ),
            baud=lk.baud,
        )

    def nav(self, now: float) -> Nav:
        m, out = self.machine, self._last_out
        g = m.goal
        diag = out.nav_diag
        res = m.last_result
        cov = m.nav_cov if g else None
        return Nav(
            t=now,
            state="idle" if g is None else "paused" if m.mode == "paused" else "navigating",
            goal=GoalMsg(
                id=g.id,
                x=g.x,
                y=g.y,
                tolerance=g.tolerance,
                radius=g.radius,
                travelled=g.travelled,
                radius_growth=g.arrival.grow_with_path,
                k_sigma=g.arrival.k_sigma,
            )
            if g
            else None,
            distance=m.goal_distance if g else None,
            pose=list(m.nav_pose) if g and m.nav_pose else None,
            pose_cov=[[float(v) for v in row] for row in cov] if cov is not None else None,
            pose_sigma=position_sigma(cov) if cov is not None else None,
            u=out.nav_u,
            w=out.nav_w,
            controllers=[
                ControllerMsg(
                    name=n,
                    u=d.u,
                    w=d.w,
                    covariance_u=_fin(d.covariance_u),
                    covariance_w=_fin(d.covariance_w),
                    active=d.active,
                    in_context=d.in_context,
                    energy=_fin(d.energy),
                )
                for n, d in diag.controllers.items()
            ]
            if diag is not None and g is not None
            else [],
            system_energy=_fin(diag.system_energy) if diag is not None and g else None,
            phase_change=bool(diag.phase_change) if diag is not None and g else False,
            elapsed=now - g.started if g else None,
            last_result=GoalResult(
                id=res.id,
                outcome=res.outcome,
                t=res.t,
                distance=res.distance,
                detail=res.detail,
                sigma=res.sigma,
                error_bound=res.error_bound,
                radius=res.radius,
            )
            if res
            else None,
        )

    def info(self) -> Info:
        ident, params = self.link.identity, self.link.params
        return Info(
            name=self.cfg.robot.name,
            key_prefix=self.prefix,
            robot=RobotIdentity(
                name=ident.name, robot_class=ident.robot_class, subclass=ident.subclass
            )
            if ident
            else None,
            robot_params=params.name if params else None,
            versions=Versions(
                bridge=_version("pioneer-bridge"),
                schema_version=SCHEMA_VERSION,
                zenoh=_version("eclipse-zenoh"),
                python=platform.python_version(),
            ),
            config=self.cfg.model_dump(mode="json"),
            keys={
                k: f"{self.prefix}/{k}"
                for k in (
                    "odom",
                    "sonar",
                    "status",
                    "nav",
                    "cmd/goal",
                    "goal",
                    "cmd/vel",
                    "cmd/stop",
                    "cmd/estop",
                    "info",
                    "alive",
                )
            },
        )

    # --- run ----------------------------------------------------------------------------------

    def run(self) -> None:
        """Open Zenoh, loop until ``stop_event``, then stop the robot, CLOSE, close Zenoh."""
        self.api = ZenohApi(self.cfg.zenoh, self.prefix, self.info, self.cfg.access)
        try:
            self._run_loop()
        finally:
            self.shutdown()

    def _run_loop(self) -> None:
        now = self.clock.now()
        self.schedule.origin = now
        last_tick = now
        ready = False
        # rate over ~2 s of ticks: SIP-aligned ticks jitter with the SIP arrival, a 1 s window
        # read up to +-5 % at 10 Hz
        recent: deque[float] = deque(maxlen=max(3, round(2 * self.cfg.loop.rate) + 1))
        while not self.stop_event.is_set():
            target = self.schedule.next_tick()
            self.link.service(target, self.stop_event, return_on_sip=self._sip_trigger)
            if self.stop_event.is_set():
                break
            now = self.clock.now()
            fresh, self.link.sip_arrived = self.link.sip_arrived, False
            due_by_sip = self._sip_trigger and fresh and target - now < self.period / 2
            if now < target and not due_by_sip:
                continue  # service() returned early (schedule re-aligned); keep waiting
            dt = now - last_tick
            recent.append(now)
            if len(recent) >= 2 and recent[-1] > recent[0]:
                self.counters.rate_hz = (len(recent) - 1) / (recent[-1] - recent[0])
            last_tick = now
            self.cycle(now, min(dt, 5 * self.period))
            self.counters.cycles += 1
            self.schedule.advance(self.clock.now())
            self.notifier.tick()
            if not ready:
                self.notifier.ready(f"running; link {self.link.state}")
                ready = True
            else:
                self.notifier.status(self._status_line())

    def _status_line(self) -> str:
        st = self.robot
        batt = f", battery {st.battery_v:.1f} V" if st is not None else ""
        return f"link {self.link.state}, mode {self.machine.mode}{batt}"

    def shutdown(self) -> None:
        """Zero velocity, STOP, CLOSE (via the client), then close Zenoh."""
        self.notifier.stopping()
        try:
            if self.link.connected:
                self.link.send(commands_si.vel(0.0))
                self.link.send(commands_si.rvel(0.0))
                self.link.send(commands_si.stop())
            self.link.close("shutdown")
        finally:
            if self.api is not None:
                self.api.close()
                self.api = None


def _fin(x: float) -> float:
    """JSON has no inf/nan: report them as a large sentinel / zero."""
    if math.isnan(x):
        return 0.0
    return x if math.isfinite(x) else 1e300 * (1 if x > 0 else -1)
