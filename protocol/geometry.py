"""Robot geometry and conversion factors (docs/protocol.md §6), body and limits in SI.

The conversion factors keep their ARIA meaning (robot units) because only `protocol/` uses them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import ProtocolError


@dataclass(frozen=True)
class SonarPose:
    """One sonar disc relative to the centre of rotation: x forward, y left (m), heading (rad)."""

    x: float
    y: float
    heading: float


@dataclass(frozen=True)
class RobotParams:
    """Per-model parameters (§6). Conversion factors in robot units, everything else SI."""

    name: str
    angle_conv: float  # rad per heading unit (§6.1)
    dist_conv: float  # mm per position unit
    vel_conv: float  # mm/s per wheel-velocity unit
    range_conv: float  # mm per sonar-range unit
    diff_conv: float  # omega [rad/s] = (R - L) [mm/s] * diff_conv / 2 (§3.2)
    vel2_divisor: int  # mm/s per VEL2 unit
    radius: float  # m
    width: float  # m
    length: float  # m
    max_vel: float  # m/s, absolute MaxVelocity
    max_rot_vel: float  # rad/s, absolute MaxRVelocity
    trans_accel: float  # m/s^2
    trans_decel: float  # m/s^2
    rot_accel: float  # rad/s^2
    rot_decel: float  # rad/s^2
    sonars: tuple[SonarPose, ...]
    sonar_max_range: float = 5.0  # m, ArSonarDevice (§6.2)
    sonar_fov: float = math.radians(15.0)  # rad

    @property
    def wheel_base(self) -> float:
        """Implied wheel base in m, b = 2 / DiffConvFactor (§6.1, an inference)."""
        return 2.0 / self.diff_conv / 1000.0


def _sonars(rows: tuple[tuple[int, int, int], ...]) -> tuple[SonarPose, ...]:
    return tuple(SonarPose(x / 1000.0, y / 1000.0, math.radians(h)) for x, y, h in rows)


# §6.3: p2dx = p3dx = p3dx-sh; 0-7 front left to right, 8-15 rear right to left.
_PIONEER_16: tuple[tuple[int, int, int], ...] = (
    (69, 136, 90),
    (114, 119, 50),
    (148, 78, 30),
    (166, 27, 10),
    (166, -27, -10),
    (148, -78, -30),
    (114, -119, -50),
    (69, -136, -90),
    (-157, -136, -90),
    (-203, -119, -130),
    (-237, -78, -150),
    (-255, -27, -170),
    (-255, 27, 170),
    (-237, 78, 150),
    (-203, 119, 130),
    (-157, 136, 90),
)
# §6.3: peoplebot-sh upper front ring (= p2pb 8-15) and upper rear ring.
_PEOPLEBOT_UPPER: tuple[tuple[int, int, int], ...] = (
    (-20, 136, 90),
    (24, 119, 50),
    (58, 78, 30),
    (77, 27, 10),
    (77, -27, -10),
    (58, -78, -30),
    (24, -119, -50),
    (-20, -136, -90),
    (-191, -136, -90),
    (-237, -119, -130),
    (-271, -78, -150),
    (-290, -27, -170),
    (-290, 27, 170),
    (-271, 78, 150),
    (-237, 119, 130),
    (-191, 136, 90),
)

# §9.2: hosts use 0.001534 (built-in table, MobileSim); the .p files' 0.00153 is 0.26 % low.
_ANGLE_CONV = 0.001534


def _pioneer(name: str, dist_conv: float, range_conv: float) -> RobotParams:
    return RobotParams(
        name=name,
        angle_conv=_ANGLE_CONV,
        dist_conv=dist_conv,
        vel_conv=1.0,
        range_conv=range_conv,
        diff_conv=0.0056,
        vel2_divisor=20,
        radius=0.25,
        width=0.425,
        length=0.511,
        max_vel=2.2,
        max_rot_vel=math.radians(500.0),
        trans_accel=0.3,  # MobileSim defaults (§6.2)
        trans_decel=0.3,
        rot_accel=math.radians(100.0),
        rot_decel=math.radians(100.0),
        sonars=_sonars(_PIONEER_16),
    )


_PEOPLEBOT_SH = RobotParams(
    name="peoplebot-sh",
    angle_conv=_ANGLE_CONV,
    dist_conv=1.0,
    vel_conv=1.0,
    range_conv=1.0,
    diff_conv=0.0060,
    vel2_divisor=20,
    radius=0.34,
    width=0.425,
    length=0.513,
    max_vel=2.2,
    max_rot_vel=math.radians(500.0),
    trans_accel=0.3,
    trans_decel=0.3,
    rot_accel=math.radians(100.0),
    rot_decel=math.radians(100.0),
    sonars=_sonars(_PIONEER_16 + _PEOPLEBOT_UPPER),
)

ROBOT_PARAMS: dict[str, RobotParams] = {
    p.name: p
    for p in (
        _pioneer("p2dx", dist_conv=0.84, range_conv=0.268),
        _pioneer("p3dx", dist_conv=0.485, range_conv=1.0),
        _pioneer("p3dx-sh", dist_conv=1.0, range_conv=1.0),
        _PEOPLEBOT_SH,
    )
}


def params_for(subclass: str) -> RobotParams:
    """Parameters for a SYNC2/CONFIGpac subclass, case-insensitive (§2.2 step 3)."""
    try:
        return ROBOT_PARAMS[subclass.strip().lower()]
    except KeyError:
        known = ", ".join(sorted(ROBOT_PARAMS))
        raise ProtocolError(f"unknown robot subclass {subclass!r}; known: {known}") from None
