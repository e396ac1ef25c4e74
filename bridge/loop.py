"""The daemon: one thread runs link I/O, the fixed-rate control cycle, and telemetry.

Cycle (at ``loop.rate`` Hz on the drift-free, SIP-aligned schedule):
  drain Zenoh requests -> mode machine -> limits (last) -> state reflection / keep-alive -> publish.
All times are simulated seconds from ``ScaledClock``.
"""

from __future__ import annotations

import logging
import math
import threading
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

from control.clock import ScaledClock
from control.navigator import FusedNavigator, NavigatorConfig
from control.outcome import ArrivalConfig
from control.planned import PlannedNavigator
from protocol import RobotState
from protocol.session import LinkDown, LinkUp, Scanned, Sensed

from .api import (
    EstopRequest,
    GoalRequest,
    InitialPoseRequest,
    Request,
    StopRequest,
    VelRequest,
    ZenohApi,
)
from .config import BridgeConfig, NavSection, localization_fields
from .estop_state import EstopStore, state_dir
from .limits import VelocityLimiter
from .link import LinkEvent, LinkSettings, RobotLink, StateChanged
from .maptelemetry import MapTelemetry, fill_localisation
from .messages import GoalReply, Info, LoopStats, Nav, Status
from .modes import Decision, ModeMachine, Output
from .navmap import MapContext, load_nav_map
from .odometry_state import OdometryStore
from .schedule import Schedule
from .sdnotify import Notifier
from .telemetry import info_msg, laser_msg, nav_msg, odom_msg, sonar_msg, status_msg

log = logging.getLogger(__name__)

SIP_LEAD = 0.002  # s, fixed schedule: tick this long after the (phase-locked) SIP arrival
SIP_FALLBACK = 0.005  # s, SIP-triggered: wait this long for a late SIP before ticking without it
GAP_WINDOW = 30  # SIP intervals used to spot a time-scale mismatch
OVERRUN_LOG = 10.0  # s (simulated): at most one overrun warning this often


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
        # the robot's learned odometry errors, kept across restarts (bridge/odometry_state.py)
        self.nav_base = navigator_config(cfg.nav)
        learned_dir = state_dir(cfg.state.dir) if cfg.nav.learn_odometry else None
        self.odometry_store = OdometryStore(learned_dir)
        hf = self.odometry_store.load(self.nav_base.heading_fix)
        self.nav_config = replace(self.nav_base, heading_fix=hf)
        self._kept: object = None  # the goal result the learned odometry was last kept after
        # the given map (nav.map; a malformed one raises MapError here: no start), its goals and
        # initial pose; map/path telemetry (bridge/maptelemetry.py)
        self.mapctx = MapContext(load_nav_map(cfg.nav.map) if cfg.nav.map else None, cfg.nav.mode)
        self.maptel = MapTelemetry(self.mapctx.frame)
        self.period = 1.0 / cfg.loop.rate
        # stop commanding motion once the newest SIP is this old (§2.4); loss at sip_timeout
        self._stale_after = min(0.5, cfg.link.sip_timeout / 2)
        # SIP-triggered (default): the tick runs as soon as the SIP is read, the schedule only
        # fires when the SIP is late by more than the lead. Above the SIP rate a smaller lead keeps
        # the SIP-triggered tick close to its slot (period error ~ lead).
        self._sip_trigger = cfg.loop.sip_trigger
        lead = min(SIP_FALLBACK, self.period / 20) if self._sip_trigger else SIP_LEAD
        self.schedule = Schedule(self.period, lead=lead)
        self._overrun_logged = -math.inf
        self.counters = LoopCounters()
        self.robot: RobotState | None = None
        self._sip_t = -math.inf
        self._fresh_sip = False
        self._nav_geometry: str | None = None
        self._gaps: deque[float] = deque(maxlen=GAP_WINDOW)  # recent SIP intervals
        self._scale_warned = False
        # odometry continuity across a reconnect (a paused goal resumes only if it holds)
        self._last_pose: tuple[float, float, float] | None = None
        self._before_loss: tuple[tuple[float, float, float] | None, str, bool] | None = None
        self._await_restore = False
        self.link = RobotLink(LinkSettings.from_config(cfg), self.clock)
        self.session = self.link.session
        self.api: ZenohApi | None = None
        self._last_out = Output(0.0, 0.0, motion=False)
        # the latched e-stop survives a restart (bridge/estop_state.py)
        self.estop_store = EstopStore(state_dir(cfg.state.dir))
        restored = self.estop_store.load()
        if restored.engaged:
            self.machine.engage_estop(self.clock.now(), restored.detail)
        self._scans: list[Scanned] = []  # laser scans of this cycle, telemetry (after the command)
        self._new_gaps: list[tuple[float, float]] = []  # (SIP interval, period), checked after
        self._replies: list[tuple[Any, GoalReply]] = []  # goal queries, answered after it too

    # --- link events ------------------------------------------------------------------------

    def _dispatch(self, events: list[LinkEvent]) -> bool:
        """React to what the link reported, in order; True if a SIP arrived."""
        sensed = False
        for ev in events:
            if isinstance(ev, Sensed):
                self._on_sip(ev.state, ev.t)
                sensed = True
            elif isinstance(ev, Scanned):
                if ev.scan.ranges:  # only robots with a laser; published after the command
                    self._scans.append(ev)
            elif isinstance(ev, LinkUp):
                self._on_link_up(ev)
            elif isinstance(ev, LinkDown):
                self._on_link_down(ev)
            elif isinstance(ev, StateChanged):
                self.notifier.status(f"link {ev.state}: {ev.detail}")
        return sensed

    def _on_sip(self, state: RobotState, t: float) -> None:
        period = self.session.sip_period
        if self._sip_t > -math.inf:
            gap = t - self._sip_t
            if gap > 1.5 * period:
                self.counters.late_sips += 1
            self._new_gaps.append((gap, period))  # time-scale check: after this cycle's command
        self._sip_t = t
        self.robot = state
        self._last_pose = (state.x, state.y, state.theta)
        self.schedule.align(t)
        self._fresh_sip = True

    def _on_link_up(self, ev: LinkUp) -> None:
        params = ev.params
        if self._nav_geometry != params.name:
            self.machine.navigator = self.mapctx.make(self.nav_config, params.sonars)
            self._nav_geometry = params.name
        self.limiter.reset()
        self.robot = None
        self._sip_t = -math.inf
        self.schedule.resync(self.clock.now())  # building a navigator is not a missed tick
        self._gaps.clear()
        self._new_gaps.clear()
        self._await_restore = self._before_loss is not None

    def _on_link_down(self, ev: LinkDown) -> None:
        if self._before_loss is None or ev.reset_notice:
            ident = self.session.identity
            who = f"{ident.name}/{ident.robot_class}/{ident.subclass}" if ident else ""
            self._before_loss = (self._last_pose, who, ev.reset_notice)
        self.machine.link_lost(ev.t, f"robot link lost ({ev.reason})")
        self.limiter.reset()
        self.robot = None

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
            where = self.mapctx.goal_xy(c)  # a map goal's name -> (x, y), or why not
            if isinstance(where, str):
                log.info("goal rejected: %s", where)
                d = Decision(False, reason=where)
                gx = gy = math.nan
            elif self.link.connected and self.robot is None and m.mode != "estop":
                where = "robot link up, its first SIP not yet in: retry in a moment"
                log.info("goal rejected: %s", where)
                d = Decision(False, reason=where)
                gx = gy = math.nan
            else:
                gx, gy = where
                d = m.request_goal(
                    gx, gy, c.tolerance, now, self.link.connected and self.robot is not None
                )
            a = m.arrival
            if d.accepted:
                grow = f", growing by {a.grow_with_path:g} x path" if a.grow_with_path else ""
                log.info(
                    "goal %s accepted: %s(%.2f, %.2f), tolerance %.3f m, radius %.3f m%s",
                    d.id,
                    f"{c.name!r} " if c.name else "",
                    gx,
                    gy,
                    d.tolerance,
                    d.radius,
                    grow,
                )
            elif not isinstance(where, str):
                log.info("goal (%.2f, %.2f) rejected: %s", gx, gy, d.reason)
            if req.query is not None:  # answered after this cycle's command (JSON, Zenoh)
                reply = self.goal_reply(d)
                if d.accepted:
                    reply.x, reply.y, reply.name = gx, gy, c.name
                self._replies.append((req.query, reply))
        elif isinstance(req, InitialPoseRequest):
            r = self.mapctx.initial_pose(req.cmd, m.navigator)
            if r.accepted:
                log.info("initial pose %s (sd %s): localisation re-initialised", r.pose, r.sigma)
            else:
                log.warning("initial pose rejected: %s", r.reason)
            if req.query is not None and self.api is not None:
                self.api.reply_initial_pose(req.query, r)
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
                self.estop_store.save(True, "engaged on cmd/estop")
            else:
                log.warning("e-stop cleared")
                m.clear_estop()
                self.estop_store.save(False, "cleared on cmd/estop")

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
        session = self.session
        ring = session.ring
        fresh = now - session.last_sip <= self._stale_after
        if self.link.connected and self.robot is not None and ring is not None and fresh:
            st = self.robot
            m.sense_contact(
                st.bumpers_front != 0, st.bumpers_rear != 0, st.stall_left or st.stall_right, now
            )
            out = m.step(now, dt, (st.x, st.y, st.theta), ring.ranges)
            if out.motion:
                v, w = self.limiter.apply(out.v, out.w, dt)  # limits applied last
            elif m.mode in ("stopped", "estop"):
                self.limiter.reset()
                v = w = 0.0
            else:
                v, w = self.limiter.apply(0.0, 0.0, dt)
            if out.send_estop:
                session.estop()
            if out.send_stop:
                session.stop()
            session.drive(v, w, out.motion, now)
            self._last_out = out
        else:
            # no link, or SIPs stale (loss not yet declared): hold zero, keep-alive only
            self.limiter.reset()
            session.drive(0.0, 0.0, False, now)
            self._last_out = Output(0.0, 0.0, motion=False)
        self.link.flush()  # the command goes out before any telemetry is built
        for gap, period in self._new_gaps:
            self._check_time_scale(gap, period)
        self._new_gaps.clear()
        if m.last_result is not self._kept:
            self._keep_learned(m.last_result)
        self._publish(now)

    def _keep_learned(self, result: object) -> None:
        """After a goal's end: write what the pose estimate has learned of the odometry."""
        self._kept = result
        nav = self.machine.navigator
        if isinstance(nav, (FusedNavigator, PlannedNavigator)):
            self.odometry_store.save(self.nav_base.heading_fix, nav.learned_odometry())

    def _publish(self, now: float) -> None:
        api, scans, replies = self.api, self._scans, self._replies
        self._scans, self._replies = [], []
        if api is None:
            return
        st, ring, params = self.robot, self.session.ring, self.link.params
        if self.link.connected and st is not None:  # odometry first: the latency-critical one
            # CLOCK_MONOTONIC SIP arrival, for the subscriber's latency
            api.publish(
                "odom", odom_msg(st, self._sip_t), attachment=f"t_sip={self.link.sip_wall:.6f}"
            )
        for query, reply in replies:
            api.reply_goal(query, reply)
        if self.link.connected and st is not None and ring is not None and params is not None:
            api.publish("sonar", sonar_msg(ring, params, self._sip_t))
        for sc in scans:
            api.publish("laser", laser_msg(sc.scan, sc.t))
        api.publish("status", self.status(now))
        api.publish("nav", self.nav(now))
        m = self.machine  # planned mode: <p>/path on change, <p>/map at most 1 Hz on change
        self.maptel.publish(api, now, m.navigator, self._last_out.nav_diag, m.goal)

    def status(self, now: float) -> Status:
        msg = status_msg(
            now,
            self.link,
            self.robot,
            self.machine,
            LoopStats(
                target_hz=self.cfg.loop.rate,
                rate_hz=self.counters.rate_hz,
                cycles=self.counters.cycles,
                overruns=self.schedule.overruns,
                late_sips=self.counters.late_sips,
                sip_age_ms=1000.0 * self.counters.sip_age,
            ),
            self.api.bad_commands if self.api else 0,
        )
        self.estop_store.verify()
        err = self.estop_store.error
        return msg.model_copy(update={"state_error": err}) if err else msg

    def nav(self, now: float) -> Nav:
        out = self._last_out
        msg = nav_msg(now, self.machine, out)
        return fill_localisation(msg, self.machine.navigator, out.nav_diag)

    def info(self) -> Info:
        msg = info_msg(self.cfg, self.prefix, self.link.identity, self.link.params)
        nav = self.machine.navigator
        learned = (
            nav.learned_odometry() if isinstance(nav, (FusedNavigator, PlannedNavigator)) else None
        )
        odo = self.odometry_store.info(self.nav_config.heading_fix, learned)
        return msg.model_copy(update={"odometry": odo})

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
            events = self.link.service(target, self.stop_event, return_on_sip=self._sip_trigger)
            fresh = self._dispatch(events)
            if self.stop_event.is_set():
                break
            now = self.clock.now()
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
            overruns, done = self.schedule.overruns, self.clock.now()
            self.schedule.advance(done)
            if self.schedule.overruns != overruns:
                self._log_overrun(max(0.0, now - target), done - now, done)
            self.notifier.tick()
            if not ready:
                self.notifier.ready(f"running; link {self.link.state}")
                ready = True
            else:
                self.notifier.status(self._status_line())

    def _log_overrun(self, late: float, took: float, now: float) -> None:
        """A tick ran more than one period past its slot (``Schedule.advance``): say when and
        why, at most every OVERRUN_LOG s (the count is in status.loop.overruns)."""
        if now - self._overrun_logged < OVERRUN_LOG:
            return
        self._overrun_logged = now
        log.warning(
            "loop overrun #%d: the tick started %.1f ms after its slot and its cycle took %.1f ms "
            "(period %.0f ms, simulated time x%g); the missed ticks are skipped",
            self.schedule.overruns,
            1e3 * late,
            1e3 * took,
            1e3 * self.period,
            self.cfg.loop.time_scale,
        )

    def _status_line(self) -> str:
        st = self.robot
        batt = f", battery {st.battery_v:.1f} V" if st is not None else ""
        return f"link {self.link.state}, mode {self.machine.mode}{batt}"

    def shutdown(self) -> None:
        """Zero velocity, STOP, CLOSE (via the client), then close Zenoh."""
        self.notifier.stopping()
        try:
            self.link.close("shutdown")  # zero velocity, STOP, CLOSE: once, via the session
        finally:
            if self.api is not None:
                self.api.close()
                self.api = None
