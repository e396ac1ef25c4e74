"""Robot->host packets of the emulated firmware, built with the protocol package's codecs.

SI in, framed bytes out. Robot units appear only here, at the protocol edge (contract rule).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from protocol.config import ConfigPacket
from protocol.geometry import RobotParams
from protocol.packets import EncoderPacket, SimStat, SyncReply
from protocol.sip import SIP_MOVING, SIP_STOPPED, Sip, SonarReading

from .physics import Limits

_ANGLE_UNIT = 2.0 * math.pi / 4096.0  # §9.2: the emulator encodes heading with 2π/4096
_POS_MASK = 0x7FFF  # §9.1 #1: 15-bit wrapping position counter (works with ARIA and p2os)
FLAG_MOTORS = 0x0001
FLAG_SONAR = 0x001E  # bits 1-4: sonar arrays enabled (MS sets all four, §7.1)


def _clamp(v: int, lo: int, hi: int) -> int:
    return max(lo, min(hi, v))


@dataclass(frozen=True)
class SipInputs:
    odom: tuple[float, float, float]  # reported pose, m / rad
    v: float  # m/s
    w: float  # rad/s
    battery_v: float
    stalled: bool
    bumped: tuple[int, int]  # front, rear masks (segment i = bit i)
    motors_enabled: bool
    sonar_on: bool
    sonar: Mapping[int, float]  # disc -> range m (new readings this SIP)
    heading_setpoint: float | None  # odometry frame, rad
    moving: bool


def build_sip(params: RobotParams, s: SipInputs, *, mobilesim: bool) -> bytes:
    """§4.1 standard SIP. MobileSim tail through SOC (N = 38 + 3n) or ARCOS up to FAULTFLAGS
    (N = 34 + 3n)."""
    x_mm, y_mm = s.odom[0] * 1000.0, s.odom[1] * 1000.0
    th = _clamp(round(s.odom[2] / _ANGLE_UNIT), -2048, 2048)
    # §7.1: L/R = v -/+ w / DiffConv (w in rad/s, DiffConv in rad/mm), / VelConv
    half = s.w / params.diff_conv
    lv = _clamp(round((s.v * 1000.0 - half) / params.vel_conv), -32768, 32767)
    rv = _clamp(round((s.v * 1000.0 + half) / params.vel_conv), -32768, 32767)
    stall = 0x0101 if s.stalled else 0
    front, rear = s.bumped
    if not mobilesim:  # §4.1: segment i -> bit i+1 of its byte; MS never sets bumpers
        stall |= ((rear << 1) & 0xFE) | (((front << 1) & 0xFE) << 8)
    flags = (FLAG_MOTORS if s.motors_enabled else 0) | (FLAG_SONAR if s.sonar_on else 0)
    max_raw = round(params.sonar_max_range * 1000.0 / params.range_conv)
    sonar = tuple(
        SonarReading(i, _clamp(round(r * 1000.0 / params.range_conv), 0, min(max_raw, 0xFFFF)))
        for i, r in sorted(s.sonar.items())
    )
    control = 0
    if not mobilesim:  # CONTROL = heading setpoint in angle units (legacy; MS sends 0)
        sp = s.odom[2] if s.heading_setpoint is None else s.heading_setpoint
        control = _clamp(round(sp / _ANGLE_UNIT), -2048, 2048)
    batt10 = _clamp(round(s.battery_v * 10.0), 0, 255)
    rot_vel10 = _clamp(round(math.degrees(s.w) * 10.0), -32768, 32767)
    sip = Sip(
        packet_id=SIP_MOVING if (s.moving and not mobilesim) else SIP_STOPPED,
        x=round(x_mm / params.dist_conv) & _POS_MASK,
        y=round(y_mm / params.dist_conv) & _POS_MASK,
        th=th,
        left_vel=lv,
        right_vel=rv,
        battery=batt10,
        stall_bumpers=stall,
        control=control,
        flags=flags,
        compass=0,
        sonar=sonar,
        grip_state=0,
        anport=0,
        analog=0,
        digin=0xFF,  # MS default (§7.1)
        digout=0xFF if mobilesim else 0,
        battery_x10=batt10,
        charge_state=0,
        rot_vel=rot_vel10,
        fault_flags=0,
        lat_vel=0 if mobilesim else None,
        temperature=-127 if mobilesim else None,  # MS: -127 = no sensor
        state_of_charge=0 if mobilesim else None,
    )
    return sip.to_bytes()


def build_config(
    params: RobotParams,
    identity: SyncReply,
    limits: Limits,
    *,
    sip_period: float,
    watchdog: float,
    autobaud: int,
    host_baud: int,
    mobilesim: bool,
) -> bytes:
    """§5.1 CONFIGpac, with the MobileSim values of the capture where nothing better exists."""
    baud_code = {9600: 0, 19200: 1, 38400: 2, 57600: 3, 115200: 4}.get(host_baud, 0)
    n_sonar = len(params.sonars)
    cfg = ConfigPacket(
        robot_type=identity.robot_class,
        subtype=identity.subclass,
        serial_number="SIM" if mobilesim else "PSIM-0001",
        unused=0,
        rot_vel_top=round(math.degrees(params.max_rot_vel)),
        trans_vel_top=round(params.max_vel * 1000.0),
        rot_accel_top=9999,
        trans_accel_top=9999,
        pwm_max=400,
        name=identity.name,
        sip_cycle=_clamp(round(sip_period * 1000.0), 1, 255),
        host_baud=baud_code,
        aux1_baud=0,
        has_gripper=0,
        front_sonar=1 if n_sonar >= 8 else 0,
        rear_sonar=1 if n_sonar >= 16 else 0,
        low_battery=115,
        rev_count=0,
        watchdog=_clamp(round(watchdog * 1000.0), 0, 0xFFFF),
        normal_mpacs=0,
        stall_val=0,
        stall_count=0,
        joy_vel=0,
        joy_rot_vel=0,
        rot_vel_max=round(math.degrees(limits.max_rot_vel)),
        trans_vel_max=round(limits.max_vel * 1000.0),
        rot_accel=round(math.degrees(limits.rot_accel)),
        rot_decel=round(math.degrees(limits.rot_decel)),
        rot_kp=0,
        rot_kv=0,
        rot_ki=0,
        trans_accel=round(limits.trans_accel * 1000.0),
        trans_decel=round(limits.trans_decel * 1000.0),
        trans_kp=0,
        trans_kv=0,
        trans_ki=0,
        front_bumps=0 if mobilesim else 5,
        rear_bumps=0 if mobilesim else 5,
        has_charger=0,
        sonar_cycle=0 if mobilesim else 40,
        reset_baud=autobaud,
        gyro_type=0,
        drift_factor=0,
        aux2_baud=0,
        aux3_baud=0,
        ticks_mm=0,
        shutdown_voltage=0,
        firmware_version="S.0" if mobilesim else "pioneer-sim 0.1",
        gyro_cw=0,
        gyro_ccw=0,
        kinematics_delay=0,
        lat_vel_top=9999 if mobilesim else 0,
        lat_accel_top=9999 if mobilesim else 0,
        lat_vel_max=0,
        lat_accel=0,
        lat_decel=0,
        powerbot_charge_threshold=0,  # the last MobileSim field (§5.1)
    )
    return cfg.to_bytes()


def build_encoder(wheel_mm: Sequence[float], ticks_per_mm: float) -> bytes:
    """ENCODERpac 0x90 (§5.2): s32 left, right counts (wrapping like a 32-bit counter)."""

    def s32(v: float) -> int:
        n = round(v * ticks_per_mm) & 0xFFFFFFFF
        return n - (1 << 32) if n >= 1 << 31 else n

    return EncoderPacket(s32(wheel_mm[0]), s32(wheel_mm[1])).to_bytes()


SIMSTAT_ODOM_ERROR = 0x04  # flags bit 2: the odometry-error block is meaningful (§7.3)


def build_simstat(
    true_pose: tuple[float, float, float],
    sip_period: float,
    odom_error: tuple[float, float, float] | None = None,
) -> bytes:
    """SIMSTAT 0x62 (§7.3): true pose in mm / deg, no georeference. `odom_error`: the emulator's
    systematic odometry error as fractions (distance, lateral, rotation), sent x 1e7 with flag
    bit 2 as MobileSim does; None (perfect odometry) sends zeros without the flag."""
    x, y, th = true_pose
    ms = _clamp(round(sip_period * 1000.0), 0, 0xFFFF)
    ex, ey, eth = odom_error if odom_error is not None else (0.0, 0.0, 0.0)

    def e7(v: float) -> int:
        return _clamp(round(v * 1e7), -(2**31), 2**31 - 1)

    return SimStat(
        flags=SIMSTAT_ODOM_ERROR if odom_error is not None else 0,
        odom_err_x=e7(ex),
        odom_err_y=e7(ey),
        odom_err_th=e7(eth),
        sim_interval=ms,
        real_interval=ms,
        last_interval=ms,
        x=round(x * 1000.0),
        y=round(y * 1000.0),
        z=0,
        th=round(math.degrees(th)),
    ).to_bytes()
