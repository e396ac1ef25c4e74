"""Command helpers taking SI units, returning framed bytes (docs/protocol.md §3.1, §3.2, §8.2).

Values are rounded to the robot's integer units (mm, mm/s, deg, deg/s, ...) exactly as ARIA's
state reflector does (§3.2); anything not representable raises ValueError, never wraps.
"""

from __future__ import annotations

import math

from .commands import Command, encode_command, encode_sim_set_pose, vel2_arg
from .geometry import RobotParams


def _units(value: float, scale: float, what: str, *, nonneg: bool = False) -> int:
    if not math.isfinite(value):
        raise ValueError(f"{what} must be finite, got {value!r}")
    u = round(value * scale)
    lo = 0 if nonneg else -32767
    if not lo <= u <= 32767:
        raise ValueError(f"{what} {value!r} is {u} robot units, outside {lo}..32767")
    return u


_MM = 1000.0
_DEG = 180.0 / math.pi


def vel(v_m_s: float) -> bytes:
    """VEL: translational velocity (m/s, + forward)."""
    return encode_command(Command.VEL, _units(v_m_s, _MM, "velocity"))


def rvel(w_rad_s: float) -> bytes:
    """RVEL: rotational velocity (rad/s, + ccw)."""
    return encode_command(Command.RVEL, _units(w_rad_s, _DEG, "rotational velocity"))


def vel2(l_m_s: float, r_m_s: float, params: RobotParams) -> bytes:
    """VEL2: independent wheel velocities in m/s, in steps of params.vel2_divisor mm/s."""
    for what, v in (("left", l_m_s), ("right", r_m_s)):
        if not math.isfinite(v):
            raise ValueError(f"{what} wheel velocity must be finite, got {v!r}")
    return encode_command(Command.VEL2, vel2_arg(l_m_s * _MM, r_m_s * _MM, params.vel2_divisor))


def head(theta_rad: float) -> bytes:
    """HEAD: absolute heading in the odometry frame, sent in (-180, 180] degrees like ARIA."""
    if not math.isfinite(theta_rad):
        raise ValueError(f"heading must be finite, got {theta_rad!r}")
    deg = round(math.degrees(theta_rad)) % 360
    return encode_command(Command.HEAD, deg - 360 if deg > 180 else deg)


def dhead(dtheta_rad: float) -> bytes:
    """DHEAD: turn relative to the current heading (rad, + ccw)."""
    return encode_command(Command.DHEAD, _units(dtheta_rad, _DEG, "heading change"))


def setv(m_s: float) -> bytes:
    """SETV: maximum translational velocity (m/s, >= 0)."""
    return encode_command(Command.SETV, _units(m_s, _MM, "max velocity", nonneg=True))


def setrv(rad_s: float) -> bytes:
    """SETRV: maximum rotational velocity (rad/s, >= 0)."""
    return encode_command(Command.SETRV, _units(rad_s, _DEG, "max rot velocity", nonneg=True))


def seta(m_s2: float) -> bytes:
    """SETA: translational acceleration if > 0, deceleration if < 0 (m/s^2)."""
    return encode_command(Command.SETA, _units(m_s2, _MM, "acceleration"))


def setra(rad_s2: float) -> bytes:
    """SETRA: rotational acceleration if > 0, deceleration if < 0 (rad/s^2)."""
    return encode_command(Command.SETRA, _units(rad_s2, _DEG, "rot acceleration"))


def move(m: float) -> bytes:
    """MOVE: translate by a distance (m, + forward)."""
    return encode_command(Command.MOVE, _units(m, _MM, "distance"))


def stop() -> bytes:
    """STOP (no argument): decelerate to 0, motors stay enabled."""
    return encode_command(Command.STOP)


def estop() -> bytes:
    """ESTOP as ARIA sends it (int 1)."""
    return encode_command(Command.ESTOP, 1)


def pulse() -> bytes:
    """PULSE: keep-alive, resets the watchdog (§2.4)."""
    return encode_command(Command.PULSE)


def enable(on: bool) -> bytes:
    return encode_command(Command.ENABLE, 1 if on else 0)


def sonar(on: bool) -> bytes:
    return encode_command(Command.SONAR, 1 if on else 0)


def config() -> bytes:
    """CONFIG request as ARIA sends it (int 1) -> CONFIGpac 0x20."""
    return encode_command(Command.CONFIG, 1)


def encoder(mode: int) -> bytes:
    """ENCODER: 0 stop, 1 one packet, 2 continuous ENCODERpac 0x90."""
    if mode not in (0, 1, 2):
        raise ValueError(f"encoder mode {mode!r} not in 0, 1, 2")
    return encode_command(Command.ENCODER, mode)


def seto() -> bytes:
    """SETO (no argument): reset odometry to (0, 0, 0)."""
    return encode_command(Command.SETO)


def open_() -> bytes:
    """OPEN as ARIA sends it (int 1)."""
    return encode_command(Command.OPEN, 1)


def close() -> bytes:
    """CLOSE as ARIA sends it (int 1)."""
    return encode_command(Command.CLOSE, 1)


def bumpstall(mode: int) -> bytes:
    """BUMPSTALL: 0 off, 1 front, 2 rear, 3 both."""
    if mode not in (0, 1, 2, 3):
        raise ValueError(f"bumpstall mode {mode!r} not in 0..3")
    return encode_command(Command.BUMPSTALL, mode)


def sim_stat(mode: int) -> bytes:
    """SIM_STAT (MobileSim, §7.2): 0 stop, 1 one, 2 every cycle -> SIMSTAT 0x62."""
    if mode not in (0, 1, 2):
        raise ValueError(f"sim_stat mode {mode!r} not in 0, 1, 2")
    return encode_command(Command.SIM_STAT, mode)


def sim_reset() -> bytes:
    """SIM_RESET (MobileSim, §7.2)."""
    return encode_command(Command.SIM_RESET)


def sim_set_pose(x: float, y: float, theta: float) -> bytes:
    """SIM_SET_POSE (MobileSim, §7.2): true pose in m, rad (sent as s32 mm, mm, deg)."""
    vals = []
    for what, v, scale in (("x", x, _MM), ("y", y, _MM), ("theta", theta, _DEG)):
        if not math.isfinite(v):
            raise ValueError(f"{what} must be finite, got {v!r}")
        vals.append(round(v * scale))
    return encode_sim_set_pose(vals[0], vals[1], vals[2])
