"""Emulated Pioneer controller firmware (sans-I/O): bytes + time in, bytes out.

The handshake is `protocol.server.ServerConnection` (§2.1); this module is everything after
OPEN: command handling (§3.1), SIP generation (§4), CONFIGpac (§5.1), ENCODERpac, SIMSTAT (§7.3),
the 2 s communication watchdog (§2.4) and the motion servers (fw_motion). It drives a
`sim_firmware.robot.SimRobot` with fixed physics steps, so a run is reproducible for a seed no
matter how the transport slices time.

Two personalities, chosen by the SYNC2 identity name (§7.1):
* MobileSim ("MobileSim"/"AMRISim"): SIP type always 0x32, MS tail through SOC, CONTROL 0,
  stall = bits 0+8 without bumpers, serial "SIM" in CONFIGpac.
* ARCOS (any other name): 0x32/0x33 stopped/moving, tail up to FAULTFLAGS, bumpers reported.
Both: motors disabled until ENABLE 1 (§2.1 step 4), sonar on at OPEN, 15-bit position counter
(§9.1 #1), watchdog that *stops* the robot (real firmware; MobileSim only warns, §2.4).
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Literal

from protocol.commands import (
    HOSTBAUD_RATES,
    Command,
    CommandPacket,
    decode_sim_set_pose,
    split_vel2,
)
from protocol.geometry import RobotParams
from protocol.packets import SyncReply
from protocol.server import (
    Closed,
    CommandReceived,
    HandshakeReset,
    Opened,
    ServerConnection,
    ServerEvent,
    ServerState,
)

from .fw_motion import MotionController, wrap_angle
from .fw_packets import (
    SipInputs,
    build_config,
    build_encoder,
    build_simstat,
    build_sip,
)
from .fw_sonar import FiringSchedule, SonarScheduleName, default_banks
from .laser import SimLaser
from .physics import Limits
from .robot import SimRobot

log = logging.getLogger("sim_firmware.firmware")

MOBILESIM_NAMES = frozenset({"mobilesim", "amrisim"})
MOTOR_TRANS_ACCEL = 5.0  # m/s^2: what the drive can do at most (firmware profiles are lower)
MOTOR_ROT_ACCEL = math.radians(1000.0)  # rad/s^2
TICKS_PER_MM = 128  # ENCODERpac scale (ARCOS TicksMM default; an assumption, §5.2)
Transport = Literal["serial", "tcp"]

# MobileSim's SRISim laser compatibility (on by default there): 35-38 drive the laser (§7.1).
_SRISIM_LASER = {
    Command.ADSEL: Command.SIM_LRF_ENABLE,
    Command.GRIPPERVAL: Command.SIM_LRF_SET_FOV_START,
    Command.GRIPPERPACREQUEST: Command.SIM_LRF_SET_FOV_END,
    Command.GYROCALCW: Command.SIM_LRF_SET_RES,
}
_LASER_COMMANDS = frozenset(_SRISIM_LASER.values())

# Commands a real controller accepts but this emulator does not model (not "unknown").
_Handler = Callable[[CommandPacket, int, float], None]

_IGNORED = frozenset(
    {
        Command.POLLING,
        Command.SAY,
        Command.JOYINFO,
        Command.SETRVDIR,
        Command.DCHEAD,  # MS ignores it (§3.1)
        Command.IMUREQUEST,
        Command.DIGOUT,
        Command.TIMER,
        Command.GRIPPER,
        Command.ADSEL,
        Command.GRIPPERVAL,
        Command.GRIPPERPACREQUEST,
        Command.GYROCALCW,
        Command.GYROCALCCW,
        Command.IOREQUEST,
        Command.PTUPOS,
        Command.TTY2,
        Command.GETAUX,
        Command.TCM2,
        Command.DOCK,
        Command.JOYDRIVE,
        Command.SONARCYCLE,
        Command.MOVINGBLINK,
        Command.AUX1BAUD,
        Command.AUX2BAUD,
        Command.AUX3BAUD,
        Command.ESTALL,
        Command.GYRO,
        Command.MESSAGE,
        Command.BATTERYINFO,  # MS ignores 62 (§7.1)
        Command.SOUNDTOG,
        Command.SOUND,
        Command.PLAYLIST,
        Command.SIM_MESSAGE,
        Command.SIM_LRF_ENABLE,  # without a laser (handled in _laser_command with one)
        Command.SIM_LRF_SET_FOV_START,
        Command.SIM_LRF_SET_FOV_END,
        Command.SIM_LRF_SET_RES,
        Command.SIM_CTRL,
        Command.SIM_MODEL_CONFIG,  # commercial MobileSim only (§7.2)
        Command.SIM_EXIT,  # only with `honour_sim_exit` (then exit_requested is set)
        Command.DIGTEMPTEST,
        Command.SPOOFANALOGTEMP,
        Command.TTY3,  # MS: old sim pose commands only in SRISim compat mode, which is off
        Command.GETAUX2,
        Command.SETSIMORIGINTH,
        Command.RESETSIMTOORIGIN,
        Command.RESET,  # MS aborts on 253/255; we stay up
        Command.MAINTENANCE,
        *range(Command.ROTKP, Command.TICKSMM + 1),
    }
)


@dataclass
class FirmwareStats:
    commands: int = 0
    unknown_commands: int = 0
    unknown_ids: Counter[int] = field(default_factory=Counter)
    ignored_commands: int = 0  # known commands this emulator does not model
    motion_ignored: int = 0  # motion while disabled / ESTOP latched
    sips_sent: int = 0
    configs_sent: int = 0
    encoders_sent: int = 0
    simstats_sent: int = 0
    laser_scans_sent: int = 0
    laser_packets_sent: int = 0
    sessions: int = 0
    closes: int = 0
    watchdog_trips: int = 0
    handshake_resets: int = 0
    host_baud: int | None = None  # last HOSTBAUD, in baud


@dataclass
class Firmware:
    robot: SimRobot
    params: RobotParams
    identity: SyncReply
    sip_period: float = 0.1  # §2.5 SipCycle
    watchdog: float = 2.0  # §2.4; 0 disables (MobileSim: warn only)
    sonar_schedule: SonarScheduleName = "all"
    physics_dt: float = 0.01
    transport: Transport = "serial"
    autobaud: int = 2  # CONFIGpac ResetBaud (§2.6, §5.1)
    host_baud: int = 9600  # current host link rate (HOSTBAUD changes it; CLOSE restores it)
    pose_log_period: float = 1.0  # true pose to the log every this many sim seconds (0 = off)
    start_time: float = 0.0
    laser: SimLaser | None = None  # a simulated LMS200 (MobileSim's laser commands, §7.2)
    honour_sim_exit: bool = False  # SIM_EXIT sets exit_requested (MobileSim exits, §7.2)
    label: str = ""  # robot name in log lines (several robots in one emulator)
    stats: FirmwareStats = field(default_factory=FirmwareStats)

    def __post_init__(self) -> None:
        self.server = ServerConnection(self.identity)
        self.mobilesim = self.identity.name.strip().lower() in MOBILESIM_NAMES
        self.motion = MotionController(self.params)
        self._t = self.start_time
        self._default_baud = self.host_baud
        self._next_pose_log = self.start_time
        self._firing = FiringSchedule(default_banks(len(self.params.sonars)))
        # A controller counts from (0, 0, 0) at power-on (the capture starts at 0 too).
        self.robot.reset_odometry((0.0, 0.0, 0.0))
        # The firmware runs the velocity profiles (fw_motion, SETA/SETRA); the body model only
        # limits what the motors can do, so SETA above the FLASH default is honoured.
        self.robot.limits = Limits.from_params(
            self.params,
            trans_accel=MOTOR_TRANS_ACCEL,
            trans_decel=MOTOR_TRANS_ACCEL,
            rot_accel=MOTOR_ROT_ACCEL,
            rot_decel=MOTOR_ROT_ACCEL,
        )
        self._wheel_mm = [0.0, 0.0]  # integrated wheel travel for ENCODERpac
        self._close_requested = False
        self.exit_requested: int | None = None  # SIM_EXIT code once asked (honour_sim_exit)
        self._wd_tripped = False
        self._last_rx: float = self._t
        self._next_sip: float = self._t + self.sip_period
        self._new_session_state()
        self._commands = self._command_table()

    # -- public API ----------------------------------------------------------------------------
    @property
    def state(self) -> ServerState:
        return self.server.state

    @property
    def now(self) -> float:
        return self._t

    def receive_data(self, data: bytes, now: float) -> None:
        self.advance(now)
        for ev in self.server.receive_data(data, now):
            self._on_event(ev, now)
        if self.server.last_packet_time is not None:
            self._last_rx = max(self._last_rx, self.server.last_packet_time)
        if self._wd_tripped and self._watchdog_ok(now):
            self._wd_tripped = False
            log.info("watchdog: packets again at t=%.2f, resuming setpoints", now)

    def advance(self, now: float) -> None:
        """Run physics in fixed steps up to `now`, emitting SIPs etc. at their scheduled times."""
        dt = self.physics_dt
        while self._t + dt <= now + 1e-9:
            self._step(dt)

    def data_to_send(self) -> bytes:
        return self.server.data_to_send()

    def next_deadline(self) -> float:
        """The next simulated time at which `advance` would produce output or state changes."""
        cands = [self._next_pose_log] if self.pose_log_period > 0 else []
        if self.state is ServerState.OPEN:
            cands.append(self._next_sip)
            if self.watchdog > 0 and not self._wd_tripped:
                cands.append(self._last_rx + self.watchdog + self.physics_dt)
        if not cands:
            return self._t + 1.0
        return max(min(cands), self._t + self.physics_dt)

    def take_close_request(self) -> bool:
        """True once after a CLOSE over TCP: the transport should close the socket (§7.1)."""
        req, self._close_requested = self._close_requested, False
        return req

    def link_lost(self, now: float) -> None:
        """The TCP client went away: MobileSim ends the session (§7.1). (A serial unplug is *not*
        this: the controller cannot notice, it stays open and the watchdog stops it, §2.4.)"""
        self.advance(now)
        if self.server.reset("client disconnected"):
            log.info("client gone at t=%.2f: session ended, motors off", now)
            self._new_session_state()
        self._close_requested = False

    def odometry(self) -> tuple[float, float, float]:
        """Pose as this firmware reports it (the robot's odometry; SETO resets it)."""
        return self.robot.odom_pose

    # -- session state -------------------------------------------------------------------------
    def _new_session_state(self) -> None:
        """FLASH defaults, restored on CLOSE (§2.1 "end")."""
        self.motion.reset()
        self.motors_enabled = False  # §2.1 step 4: disabled after connecting
        self.sonar_on = True  # MS: on from the start; ARCOS leaves it to SONAR (§10.3)
        self.encoder_mode = 0
        self.simstat_mode = 0
        self.bumpstall = 0
        self.battery_override: float | None = None
        self._pending: list[bytes] = []  # replies sent right after the next SIP (capture order)
        self._sonar_new: dict[int, float] = {}
        self._wd_tripped = False
        self._last_rx = self._t
        self._next_sip = self._t + self.sip_period
        self.host_baud = self._default_baud
        if self.laser is not None:
            self.laser.reset()  # off until the client enables it (MobileSim)

    def _on_event(self, ev: ServerEvent, now: float) -> None:
        if isinstance(ev, Opened):
            self._new_session_state()
            self._last_rx = now
            self._next_sip = now + self.sip_period  # first SIP one cycle after OPEN (capture)
            self._firing.restart(now)
            self.stats.sessions += 1
            log.info("OPEN at t=%.2f: SIPs every %.0f ms", now, self.sip_period * 1000)
        elif isinstance(ev, Closed):
            self.stats.closes += 1
            log.info("CLOSE at t=%.2f: motors off, back to wait-for-sync", now)
            self._new_session_state()
            if self.transport == "tcp":
                self._close_requested = True
        elif isinstance(ev, HandshakeReset):
            self.stats.handshake_resets += 1
            log.debug("handshake reset: %s", ev.reason)
        elif isinstance(ev, CommandReceived):
            self._on_command(ev.cmd, now)

    # -- commands (§3.1) -----------------------------------------------------------------------
    def _motion_allowed(self) -> bool:
        if not self.motors_enabled:
            self.stats.motion_ignored += 1
            return False
        return True

    def _on_command(self, cmd: CommandPacket, now: float) -> None:
        self.stats.commands += 1
        c = cmd.command
        iv = 0 if cmd.value is None else cmd.value
        if c == Command.PULSE:
            return  # only resets the watchdog
        if self.laser is not None:
            if self.mobilesim and c in _SRISIM_LASER:
                c = _SRISIM_LASER[Command(c)]
            if c in _LASER_COMMANDS:
                self._laser_command(c, iv)
                return
        handler = self._commands.get(c)
        if handler is not None:
            handler(cmd, iv, now)
        else:
            self._not_handled(c)

    def _command_table(self) -> dict[int, _Handler]:
        """{command: handler}; each gets the packet, its integer argument (0 if none) and now."""
        motion = self._cmd_motion
        return {
            Command.PULSE: lambda cmd, iv, now: None,  # only resets the watchdog
            Command.ENABLE: self._cmd_enable,
            Command.VEL: motion,
            Command.RVEL: motion,
            Command.ROTATE: motion,
            Command.VEL2: motion,
            Command.HEAD: motion,
            Command.DHEAD: self._cmd_dhead,
            Command.MOVE: self._cmd_move,
            Command.STOP: lambda cmd, iv, now: self.motion.stop(),
            Command.ESTOP: self._cmd_estop,
            Command.QSTOP: self._cmd_estop,  # MS: QSTOP is handled like ESTOP
            Command.SETV: self._cmd_setv,
            Command.SETRV: self._cmd_setrv,
            Command.SETA: self._cmd_seta,
            Command.SETRA: self._cmd_setra,
            Command.SONAR: self._cmd_sonar,
            Command.CONFIG: lambda cmd, iv, now: self._pending.append(self._config_bytes()),
            Command.ENCODER: self._cmd_encoder,
            Command.SETO: lambda cmd, iv, now: self._seto(cmd),
            Command.BUMPSTALL: self._cmd_bumpstall,
            Command.HOSTBAUD: self._cmd_hostbaud,
            Command.BATTEST: self._cmd_battest,
            Command.SIM_STAT: self._cmd_sim_stat,
            Command.SIM_SET_POSE: self._cmd_sim_set_pose,
            Command.SIM_RESET: self._cmd_sim_reset,
            Command.SIM_EXIT: self._cmd_sim_exit,
        }

    def _cmd_enable(self, cmd: CommandPacket, iv: int, now: float) -> None:
        m = self.motion
        self.motors_enabled = abs(iv) != 0  # MS uses the magnitude
        m.stop()
        m.v_out = m.w_out = 0.0
        log.info("motors %s", "enabled" if self.motors_enabled else "disabled")

    def _cmd_motion(self, cmd: CommandPacket, iv: int, now: float) -> None:
        if not self._motion_allowed():
            return
        m, c = self.motion, cmd.command
        if c == Command.VEL:
            ok = m.set_vel(iv / 1000.0)
        elif c in (Command.RVEL, Command.ROTATE):
            ok = m.set_rvel(math.radians(iv))
        elif c == Command.VEL2:
            left, right = split_vel2(iv, self.params.vel2_divisor)
            ok = m.set_wheels(left / 1000.0, right / 1000.0)
        else:
            ok = m.set_heading(math.radians(iv))
        if not ok:
            self.stats.motion_ignored += 1

    def _cmd_dhead(self, cmd: CommandPacket, iv: int, now: float) -> None:
        m = self.motion
        if self._motion_allowed() and not m.set_heading(self.odometry()[2] + math.radians(iv)):
            self.stats.motion_ignored += 1

    def _cmd_move(self, cmd: CommandPacket, iv: int, now: float) -> None:
        if self._motion_allowed() and not self.motion.move(iv / 1000.0):
            self.stats.motion_ignored += 1

    def _cmd_estop(self, cmd: CommandPacket, iv: int, now: float) -> None:
        self.motion.estop()
        self.robot.halt()  # fast stop, overriding the decel limits
        log.info("ESTOP at t=%.2f", now)

    def _cmd_setv(self, cmd: CommandPacket, iv: int, now: float) -> None:
        m = self.motion
        m.limits = replace(m.limits, max_vel=min(abs(iv) / 1000.0, self.params.max_vel))

    def _cmd_setrv(self, cmd: CommandPacket, iv: int, now: float) -> None:
        m, top = self.motion, self.params.max_rot_vel
        m.limits = replace(m.limits, max_rot_vel=min(math.radians(abs(iv)), top))

    def _cmd_seta(self, cmd: CommandPacket, iv: int, now: float) -> None:
        m = self.motion  # > 0 accel, < 0 decel (§3.1)
        if iv > 0:
            m.limits = replace(m.limits, trans_accel=iv / 1000.0)
        elif iv < 0:
            m.limits = replace(m.limits, trans_decel=-iv / 1000.0)

    def _cmd_setra(self, cmd: CommandPacket, iv: int, now: float) -> None:
        m = self.motion
        if iv > 0:
            m.limits = replace(m.limits, rot_accel=math.radians(iv))
        elif iv < 0:
            m.limits = replace(m.limits, rot_decel=math.radians(-iv))

    def _cmd_sonar(self, cmd: CommandPacket, iv: int, now: float) -> None:
        self.sonar_on = abs(iv) != 0
        self._sonar_new.clear()

    def _cmd_encoder(self, cmd: CommandPacket, iv: int, now: float) -> None:
        self.encoder_mode = min(abs(iv), 2)  # 0 stop, 1 one, >=2 continuous (§3.1)

    def _cmd_bumpstall(self, cmd: CommandPacket, iv: int, now: float) -> None:
        self.bumpstall = abs(iv) & 3

    def _cmd_hostbaud(self, cmd: CommandPacket, iv: int, now: float) -> None:
        mag = abs(iv)
        baud = HOSTBAUD_RATES[mag] if mag < len(HOSTBAUD_RATES) else None  # §2.6
        self.stats.host_baud = baud
        if baud is not None and self.transport == "serial":
            self.host_baud = baud
            log.info("HOSTBAUD %d -> %d baud", mag, baud)

    def _cmd_battest(self, cmd: CommandPacket, iv: int, now: float) -> None:
        mag = abs(iv)  # §3.1: fake battery, tenths of a volt, 0 = real (MS)
        self.battery_override = mag / 10.0 if mag else None

    def _cmd_sim_stat(self, cmd: CommandPacket, iv: int, now: float) -> None:
        self.simstat_mode = min(abs(iv), 2)

    def _cmd_sim_set_pose(self, cmd: CommandPacket, iv: int, now: float) -> None:
        pose = decode_sim_set_pose(cmd)
        if pose is not None:
            x, y, th = pose
            self.robot.set_true_pose(x / 1000.0, y / 1000.0, math.radians(th))

    def _cmd_sim_reset(self, cmd: CommandPacket, iv: int, now: float) -> None:
        self.robot.reset(odometry=(0.0, 0.0, 0.0))  # §7.2: odometry 0,0,0, back to the start
        self.motion.stop()

    def _cmd_sim_exit(self, cmd: CommandPacket, iv: int, now: float) -> None:
        if not self.honour_sim_exit:
            self._not_handled(cmd.command)
            return
        self.exit_requested = iv
        log.info("SIM_EXIT %d at t=%.2f: the simulator exits", iv, now)

    def _not_handled(self, c: int) -> None:
        if c in _IGNORED:
            self.stats.ignored_commands += 1
        else:
            self.stats.unknown_commands += 1
            self.stats.unknown_ids[c] += 1
            log.debug("unknown command %d ignored", c)

    def _laser_command(self, c: int, iv: int) -> None:
        laser = self.laser
        assert laser is not None
        if c == Command.SIM_LRF_ENABLE:
            laser.enable(abs(iv))
            log.info("laser %s", ("off", "on", "on (extended)")[laser.mode])
        elif c == Command.SIM_LRF_SET_FOV_START:
            laser.set_start(iv)
        elif c == Command.SIM_LRF_SET_FOV_END:
            laser.set_end(iv)
        else:
            laser.set_increment(iv)

    def _seto(self, cmd: CommandPacket) -> None:
        """SETO: odometry to (0,0,0); MS also accepts x, y, th as 3 x s16 (mm, mm, deg, §3.1)."""
        extra = cmd.data or b""
        pose = (0.0, 0.0, 0.0)
        if cmd.value is not None and len(extra) >= 4:
            y = int.from_bytes(extra[0:2], "little", signed=True)
            th = int.from_bytes(extra[2:4], "little", signed=True)
            pose = (cmd.value / 1000.0, y / 1000.0, wrap_angle(math.radians(th)))
        self.robot.reset_odometry(pose)

    def _config_bytes(self) -> bytes:
        self.stats.configs_sent += 1
        return build_config(
            self.params,
            self.identity,
            self.motion.limits,
            sip_period=self.sip_period,
            watchdog=self.watchdog or 2.0,
            autobaud=self.autobaud,
            host_baud=self.host_baud,
            mobilesim=self.mobilesim,
        )

    # -- time ----------------------------------------------------------------------------------
    def _watchdog_ok(self, now: float) -> bool:
        return self.watchdog <= 0 or now - self._last_rx <= self.watchdog

    def _step(self, dt: float) -> None:
        r = self.robot
        is_open = self.state is ServerState.OPEN
        t = self._t + dt
        if is_open and not self._wd_tripped and not self._watchdog_ok(t):
            self._wd_tripped = True
            self.stats.watchdog_trips += 1
            log.warning("watchdog: no packet for %.1f s at t=%.2f, stopping", self.watchdog, t)
        hold = not is_open or not self.motors_enabled or self._wd_tripped
        v, w = self.motion.step(dt, self.odometry()[2], r.v, r.w, hold=hold)
        r.command(v, w)
        r.step(dt)
        self._t = t
        half = r.w * self.params.wheel_base / 2.0 * 1000.0
        self._wheel_mm[0] += (r.v * 1000.0 - half) * dt
        self._wheel_mm[1] += (r.v * 1000.0 + half) * dt
        if self.bumpstall and is_open:
            front, rear = r.bumped
            if (self.bumpstall & 1 and front) or (self.bumpstall & 2 and rear):
                self.motion.stop()
        if is_open:
            if self.sonar_on and self.sonar_schedule == "firmware":
                fired = self._firing.due(t)
                if fired:
                    ranges = r.sonar_ranges()
                    for _, discs in fired:
                        for d in discs:
                            self._sonar_new[d] = float(ranges[d])
            if t >= self._next_sip - 1e-9:
                self._emit_cycle()
                self._next_sip += self.sip_period
                if self._next_sip <= t:  # never burst after a long pause
                    self._next_sip = t + self.sip_period
        if self.pose_log_period > 0 and t >= self._next_pose_log - 1e-9:
            x, y, th = r.true_pose
            ox, oy, oth = self.odometry()
            log.info(
                "TRUE_POSE t=%.2f x=%.4f y=%.4f th=%.4f odom_x=%.4f odom_y=%.4f odom_th=%.4f%s",
                t,
                x,
                y,
                th,
                ox,
                oy,
                oth,
                f" robot={self.label}" if self.label else "",
            )
            self._next_pose_log = t + self.pose_log_period

    def _emit_cycle(self) -> None:
        """One SIP cycle: SIP, then ENCODERpac/SIMSTAT/queued replies (capture order, §2.1)."""
        r = self.robot
        if self.sonar_on:
            if self.sonar_schedule == "all":
                ranges = r.sonar_ranges()
                sonar = {i: float(ranges[i]) for i in range(len(ranges))}
            else:
                sonar, self._sonar_new = self._sonar_new, {}
        else:
            sonar = {}
        heading_sp = self.motion.heading_setpoint
        inputs = SipInputs(
            odom=self.odometry(),
            v=r.v,
            w=r.w,
            battery_v=r.battery_v if self.battery_override is None else self.battery_override,
            stalled=r.stalled,
            bumped=r.bumped,
            motors_enabled=self.motors_enabled,
            sonar_on=self.sonar_on,
            sonar=sonar,
            heading_setpoint=heading_sp,
            moving=abs(self.motion.v_out) > 1e-4 or abs(self.motion.w_out) > 1e-4,
        )
        s = self.server
        s.send(build_sip(self.params, inputs, mobilesim=self.mobilesim))
        self.stats.sips_sent += 1
        if self.encoder_mode:
            s.send(build_encoder(self._wheel_mm, TICKS_PER_MM))
            self.stats.encoders_sent += 1
            if self.encoder_mode == 1:
                self.encoder_mode = 0
        if self.simstat_mode:
            odo = r.odometry
            err = None
            if odo.noise.enabled:
                err = (odo.distance_factor - 1.0, 0.0, odo.rotation_factor - 1.0)
            s.send(build_simstat(r.true_pose, self.sip_period, err))
            self.stats.simstats_sent += 1
            if self.simstat_mode == 1:
                self.simstat_mode = 0
        for b in self._pending:
            s.send(b)
        self._pending.clear()
        if self.laser is not None and self.laser.enabled:  # MS: a whole scan after each SIP
            pkts = self.laser.packets(r.world, r.true_pose)
            for b in pkts:
                s.send(b)
            self.stats.laser_scans_sent += 1
            self.stats.laser_packets_sent += len(pkts)
