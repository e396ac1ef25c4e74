"""SIP -> SI robot state, with the wrapping position counter unwrapped (docs/protocol.md §4.1, §6.1,
§9.1 #1)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .angles import wrap_angle
from .geometry import RobotParams
from .sip import SIP_MOVING, Sip

_MASK = 0x7FFF  # §4.1: ARIA keeps 15 bits; masking also handles MobileSim's 16-bit counter
_HALF = 0x4000


def _signed15(raw: int) -> int:
    v = raw & _MASK
    return v - 0x8000 if v >= _HALF else v


@dataclass
class RobotState:
    """Robot state in SI (m, rad, s, V). Odometry pose is relative to the firmware's origin."""

    x: float
    y: float
    theta: float  # (-pi, pi]
    v: float  # m/s
    w: float  # rad/s, + ccw
    left_vel: float  # m/s
    right_vel: float
    battery_v: float
    stall_left: bool
    stall_right: bool
    bumpers_front: int  # segment i = bit i
    bumpers_rear: int
    motors_enabled: bool
    sonar_enabled: bool
    estop: bool
    moving: bool  # SIP type 0x33 or a nonzero wheel velocity (MobileSim always sends 0x32)
    sonar: dict[int, float] = field(default_factory=dict)  # new readings this SIP, m
    raw: Sip = field(default_factory=Sip)


class SipInterpreter:
    """Turns successive SIPs into RobotState for one robot model.

    Position deltas are taken modulo 2^15 (half range 16384 units), which unwraps both the
    15-bit ARCOS counter and MobileSim's 16-bit one as long as the robot moves less than 16384
    units between SIPs. The first SIP's counter is read as a signed 15-bit value, so a robot
    near its origin (e.g. MobileSim at -5 mm = 0xFFFB) starts at the right place.
    """

    def __init__(self, params: RobotParams) -> None:
        self.params = params
        self._last: tuple[int, int] | None = None
        self._ux = 0  # unwrapped position, robot units
        self._uy = 0

    def _unwrap(self, x: int, y: int) -> tuple[int, int]:
        if self._last is None:
            self._ux, self._uy = _signed15(x), _signed15(y)
        else:
            lx, ly = self._last
            dx = (x - lx) & _MASK
            dy = (y - ly) & _MASK
            self._ux += dx - 0x8000 if dx >= _HALF else dx
            self._uy += dy - 0x8000 if dy >= _HALF else dy
        self._last = (x, y)
        return self._ux, self._uy

    def update(self, sip: Sip) -> RobotState:
        p = self.params
        ux, uy = self._unwrap(sip.x, sip.y)
        left = sip.left_vel * p.vel_conv / 1000.0
        right = sip.right_vel * p.vel_conv / 1000.0
        if sip.rot_vel is not None:  # §4.1 ROTVEL deg/s x 10, finer than the wheel estimate
            w = math.radians(sip.rot_vel / 10.0)
        else:  # §3.2: omega = (R - L) / 2 x DiffConvFactor, wheel speeds in mm/s
            w = (right - left) * 1000.0 / 2.0 * p.diff_conv
        batt = sip.battery_x10 if sip.battery_x10 is not None else sip.battery
        sb = sip.stall_bumpers
        n_sonar = len(p.sonars)
        rc = p.range_conv / 1000.0
        return RobotState(
            x=ux * p.dist_conv / 1000.0,
            y=uy * p.dist_conv / 1000.0,
            theta=wrap_angle(sip.th * p.angle_conv),
            v=(left + right) / 2.0,
            w=w,
            left_vel=left,
            right_vel=right,
            battery_v=batt / 10.0,
            stall_left=bool(sb & 0x0001),
            stall_right=bool(sb & 0x0100),
            bumpers_front=(sb >> 9) & 0x7F,
            bumpers_rear=(sb >> 1) & 0x7F,
            motors_enabled=bool(sip.flags & 0x0001),
            sonar_enabled=bool(sip.flags & 0x001E),
            estop=bool(sip.flags & 0x0020),
            moving=sip.packet_id == SIP_MOVING or sip.left_vel != 0 or sip.right_vel != 0,
            # ARIA ignores disc numbers its parameter file does not know (§4.1)
            sonar={num: rng * rc for num, rng in sip.sonar if num < n_sonar},
            raw=sip,
        )
