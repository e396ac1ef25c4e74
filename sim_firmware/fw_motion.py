"""Firmware motion servers: setpoints, velocity profiles, MOVE/HEAD, ESTOP latch (SI units).

Commands arrive in robot units and are converted by the firmware (§3.2: ARIA sends mm, mm/s,
deg, deg/s). This module only sees SI. It produces the profiled (v, w) the firmware hands to the
simulated drive each physics step, like the ARCOS servo loop.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from protocol.angles import wrap_angle
from protocol.geometry import RobotParams

from .physics import Limits

_V_EPS = 0.001  # m/s: "stopped" for the ESTOP latch (§3.1 ESTOP, MS behaviour)
_W_EPS = math.radians(0.5)
_MOVE_DONE = 0.002  # m
_HEAD_DONE = math.radians(0.5)


class TransMode(enum.Enum):
    VEL = "vel"  # VEL / STOP
    MOVE = "move"  # MOVE distance
    WHEELS = "wheels"  # VEL2 (drives both axes)


class RotMode(enum.Enum):
    RVEL = "rvel"  # RVEL / ROTATE
    HEAD = "head"  # HEAD / DHEAD
    WHEELS = "wheels"


def _ramp(current: float, target: float, accel: float, decel: float, dt: float) -> float:
    """Move `current` toward `target`: accel when speeding up, decel when slowing down."""
    speeding_up = abs(target) > abs(current) and (current * target >= 0.0)
    step = (accel if speeding_up else decel) * dt
    if abs(target - current) <= step:
        return target
    return current + math.copysign(step, target - current)


def _profile(remaining: float, vmax: float, decel: float) -> float:
    """Fastest speed that still stops within `remaining` (trapezoidal profile)."""
    return math.copysign(min(vmax, math.sqrt(2.0 * decel * abs(remaining))), remaining)


@dataclass
class MotionController:
    params: RobotParams

    def __post_init__(self) -> None:
        self.limits = Limits.flash_defaults(self.params)  # current (SETV/SETA ... replace it)
        self.reset()

    def reset(self) -> None:
        """Everything stopped, FLASH-default limits (CLOSE / new session)."""
        self.limits = Limits.flash_defaults(self.params)
        self.trans_mode = TransMode.VEL
        self.rot_mode = RotMode.RVEL
        self.v_target = 0.0
        self.w_target = 0.0
        self.move_left = 0.0  # m still to go for MOVE
        self.heading_target = 0.0  # odometry frame, rad
        self.v_out = 0.0  # profiled output (m/s, rad/s)
        self.w_out = 0.0
        self.estop_latched = False

    # -- setpoints (return False when ignored because of the ESTOP latch) ----------------------
    def _accepting(self) -> bool:
        return not self.estop_latched

    def set_vel(self, v: float) -> bool:
        if not self._accepting():
            return False
        if self.rot_mode is RotMode.WHEELS:
            self.rot_mode, self.w_target = RotMode.RVEL, 0.0
        self.trans_mode = TransMode.VEL
        self.v_target = max(-self.limits.max_vel, min(self.limits.max_vel, v))
        return True

    def set_rvel(self, w: float) -> bool:
        if not self._accepting():
            return False
        if self.trans_mode is TransMode.WHEELS:
            self.trans_mode, self.v_target = TransMode.VEL, 0.0
        self.rot_mode = RotMode.RVEL
        self.w_target = max(-self.limits.max_rot_vel, min(self.limits.max_rot_vel, w))
        return True

    def set_wheels(self, left: float, right: float) -> bool:
        """VEL2 (§3.2): v = (L + R)/2, w = (R - L)/b."""
        if not self._accepting():
            return False
        self.trans_mode, self.rot_mode = TransMode.WHEELS, RotMode.WHEELS
        self.v_target = (left + right) / 2.0
        self.w_target = (right - left) / self.params.wheel_base
        return True

    def set_heading(self, theta: float) -> bool:
        if not self._accepting():
            return False
        if self.trans_mode is TransMode.WHEELS:
            self.trans_mode, self.v_target = TransMode.VEL, 0.0
        self.rot_mode = RotMode.HEAD
        self.heading_target = wrap_angle(theta)
        return True

    def move(self, distance: float) -> bool:
        if not self._accepting():
            return False
        if self.rot_mode is RotMode.WHEELS:
            self.rot_mode, self.w_target = RotMode.RVEL, 0.0
        self.trans_mode = TransMode.MOVE
        self.move_left = distance
        return True

    def stop(self) -> None:
        """STOP (§3.1): decelerate to zero with the normal limits; motors stay enabled."""
        self.trans_mode, self.rot_mode = TransMode.VEL, RotMode.RVEL
        self.v_target = self.w_target = 0.0

    def estop(self) -> None:
        """ESTOP: immediate stop, overriding the decel limits; latched until stopped (§3.1)."""
        self.stop()
        self.v_out = self.w_out = 0.0
        self.estop_latched = True

    # -- servo step ----------------------------------------------------------------------------
    def step(
        self, dt: float, theta: float, v_meas: float, w_meas: float, *, hold: bool
    ) -> tuple[float, float]:
        """Advance the profile by dt. `theta` is the odometry heading; `hold` = watchdog/disabled
        (ramp to zero with the decel limits but keep the setpoints, §2.4)."""
        lim = self.limits
        if self.estop_latched:
            if abs(v_meas) < _V_EPS and abs(w_meas) < _W_EPS:
                self.estop_latched = False
            return 0.0, 0.0
        if self.trans_mode is TransMode.MOVE:
            self.move_left -= v_meas * dt
            vt = 0.0 if abs(self.move_left) < _MOVE_DONE else self.move_left
            if vt:
                vt = _profile(vt, lim.max_vel, lim.trans_decel)
        else:
            vt = self.v_target
        if self.rot_mode is RotMode.HEAD:
            err = wrap_angle(self.heading_target - theta)
            wt = 0.0 if abs(err) < _HEAD_DONE else _profile(err, lim.max_rot_vel, lim.rot_decel)
        else:
            wt = self.w_target
        if hold:
            vt = wt = 0.0
        self.v_out = _ramp(self.v_out, vt, lim.trans_accel, lim.trans_decel, dt)
        self.w_out = _ramp(self.w_out, wt, lim.rot_accel, lim.rot_decel, dt)
        return self.v_out, self.w_out

    @property
    def heading_setpoint(self) -> float | None:
        return self.heading_target if self.rot_mode is RotMode.HEAD else None
