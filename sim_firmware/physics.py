"""Unicycle body kinematics with speed/acceleration limits and disc-vs-wall collision.

Kinematics: paper eq. (1), x' = u cos(theta), y' = u sin(theta), theta' = omega. Velocities ramp
towards the setpoints at the accel/decel limits (docs/protocol.md §6.2, MobileSim defaults), the
ramp is integrated exactly, and the pose advances along the constant-curvature arc of the step.

Collision: the body is a disc (RobotRadius, §6.2). Each step sweeps the disc along the step's
chord and stops it at the first contact (time of impact against segments inflated by the radius),
so it can never tunnel through a zero-thickness wall. Blocked motion zeroes the translational
velocity and sets `stalled` (both wheels, §4.1 STALL bits 0 and 8); contacts set bumper segment
bits by bearing (§4.1 bumper geometry). Rotating in place never collides (the body is a disc
centred on the rotation axis) and motion away from a contact is free, so the robot can back off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from protocol.angles import wrap_angle

if TYPE_CHECKING:
    from protocol.geometry import RobotParams

    from .world import SegmentArrays, World

CONTACT_SKIN = 0.005  # m: a wall within radius + skin is "in contact" (bumper pressed)
NUM_BUMPERS = 5  # per ring, p2dx/p3dx NumFrontBumpers = NumRearBumpers = 5 (§6.2)
_BUMPER_SPAN = math.radians(135.0)  # segments spread over 135 degrees (§4.1)


@dataclass(frozen=True, slots=True)
class Limits:
    """Speed (m/s, rad/s) and acceleration (m/s², rad/s²) limits: accelerations positive,
    speeds >= 0 (SETV 0 holds the robot). One type for the body model and the firmware's
    current limits (SETV/SETRV/SETA/SETRA replace it, §3.1)."""

    max_vel: float
    max_rot_vel: float
    trans_accel: float
    trans_decel: float
    rot_accel: float
    rot_decel: float

    def __post_init__(self) -> None:
        for name in self.__slots__:
            value = getattr(self, name)
            low_ok = value >= 0.0 if name in ("max_vel", "max_rot_vel") else value > 0.0
            if not (low_ok and math.isfinite(value)):
                raise ValueError(f"Limits.{name} must be positive and finite, got {value!r}")

    @classmethod
    def from_params(cls, params: RobotParams, **overrides: float) -> Limits:
        """The robot class limits (§6.2); keyword overrides, e.g. from SETV/SETA commands."""
        base = cls(
            max_vel=params.max_vel,
            max_rot_vel=params.max_rot_vel,
            trans_accel=params.trans_accel,
            trans_decel=params.trans_decel,
            rot_accel=params.rot_accel,
            rot_decel=params.rot_decel,
        )
        return replace(base, **overrides) if overrides else base

    @classmethod
    def flash_defaults(cls, params: RobotParams) -> Limits:
        """The firmware's FLASH defaults, restored on CLOSE (§2.1). MobileSim: TransVelMax 3000
        capped by the absolute max, RotVelMax 150 deg/s (§6.2)."""
        return cls.from_params(
            params,
            max_vel=min(params.max_vel, 3.0),
            max_rot_vel=min(params.max_rot_vel, math.radians(150.0)),
        )


@dataclass(slots=True)
class Body:
    """True state of the robot body in the world frame (SI)."""

    x: float
    y: float
    theta: float
    v: float = 0.0
    w: float = 0.0
    stalled: bool = False  # translation blocked by a wall this step (both wheels)
    bumpers_front: int = 0  # bit i = front segment i pressed (i = 0 leftmost)
    bumpers_rear: int = 0  # bit i = rear segment i pressed
    distance: float = 0.0  # signed translation performed by the last step (m)
    rotation: float = 0.0  # rotation performed by the last step (rad)

    @property
    def in_contact(self) -> bool:
        return bool(self.bumpers_front or self.bumpers_rear)


def ramp(v0: float, target: float, accel: float, decel: float, dt: float) -> tuple[float, float]:
    """Velocity after `dt` moving towards `target`, and its exact time integral.

    Speeding up (same sign, larger magnitude) uses `accel`; slowing down uses `decel`; a sign
    change first decelerates to zero.
    """
    v = v0
    integral = 0.0
    left = dt
    while left > 0.0 and v != target:
        if v != 0.0 and (target == 0.0 or (v > 0.0) != (target > 0.0)):
            goal, rate = 0.0, decel  # slow down to a stop first
        elif abs(target) > abs(v):
            goal, rate = target, accel
        else:
            goal, rate = target, decel
        need = abs(goal - v) / rate
        step = min(need, left)
        v_next = goal if step == need else v + math.copysign(rate * step, goal - v)
        integral += 0.5 * (v + v_next) * step
        v = v_next
        left -= step
    return v, integral + v * left


def bumper_bits(bearings: np.ndarray) -> tuple[int, int]:
    """Front and rear bumper masks for contact bearings (rad, robot frame, 0 = ahead).

    §4.1: front segment i is centred at -(i*135/n + 67.5/n - 67.5) deg, the rear ring at the
    same angle + 180 deg. Each contact presses the nearest segment of the ring on its half.
    """
    front = 0
    rear = 0
    half = _BUMPER_SPAN / 2.0
    width = _BUMPER_SPAN / NUM_BUMPERS
    for b in bearings.tolist():
        b = wrap_angle(b)
        if abs(b) <= math.pi / 2.0:
            i = round((half - width / 2.0 - b) / width)
            front |= 1 << min(max(i, 0), NUM_BUMPERS - 1)
        else:
            b = wrap_angle(b - math.pi)
            i = round((half - width / 2.0 - b) / width)
            rear |= 1 << min(max(i, 0), NUM_BUMPERS - 1)
    return front, rear


def _closest(seg: SegmentArrays, x: float, y: float) -> tuple[np.ndarray, ...]:
    """Distance and closest points from (x, y) to each segment."""
    ax, ay, ex, ey, inv_l2 = seg
    u = np.minimum(np.maximum(((x - ax) * ex + (y - ay) * ey) * inv_l2, 0.0), 1.0)
    qx = ax + u * ex
    qy = ay + u * ey
    return np.hypot(qx - x, qy - y), qx, qy


def _subset(seg: SegmentArrays, mask: np.ndarray) -> SegmentArrays:
    ax, ay, ex, ey, inv_l2 = seg
    return (ax[mask], ay[mask], ex[mask], ey[mask], inv_l2[mask])


def time_of_impact(seg: SegmentArrays, x: float, y: float, dx: float, dy: float, r: float) -> float:
    """Smallest tau in [0, 1] at which a disc of radius r moving from (x, y) by (dx, dy) touches
    a segment (all farther than r at tau = 0); math.inf if none."""
    ax, ay, ex, ey, inv_l2 = seg
    length = np.hypot(ex, ey)
    nx = -ey / length
    ny = ex / length
    best = math.inf
    with np.errstate(divide="ignore", invalid="ignore"):
        # Side faces: signed distance to the line goes from sd0 to sd0 + tau * rate.
        sd0 = (x - ax) * nx + (y - ay) * ny
        rate = dx * nx + dy * ny
        side = np.where(sd0 >= 0.0, 1.0, -1.0)
        tau = (side * r - sd0) / rate
        u = ((x + tau * dx - ax) * ex + (y + tau * dy - ay) * ey) * inv_l2
        ok = (side * rate < 0.0) & (tau >= 0.0) & (tau <= 1.0) & (u >= 0.0) & (u <= 1.0)
        if ok.any():
            best = float(tau[ok].min())
        # End caps: |p0 - P + tau d|^2 = r^2.
        a = dx * dx + dy * dy
        for px, py in ((ax, ay), (ax + ex, ay + ey)):
            wx = x - px
            wy = y - py
            b = 2.0 * (wx * dx + wy * dy)
            c = wx * wx + wy * wy - r * r
            disc = b * b - 4.0 * a * c
            tau = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * a)
            ok = (disc >= 0.0) & (b < 0.0) & (tau >= 0.0) & (tau <= 1.0)
            if ok.any():
                best = min(best, float(tau[ok].min()))
    return best


def step_body(
    body: Body,
    world: World,
    v_cmd: float,
    w_cmd: float,
    dt: float,
    limits: Limits,
    radius: float = 0.25,
) -> Body:
    """Advance the body by `dt` seconds towards setpoints (v_cmd, w_cmd); returns a new Body."""
    v_cmd = min(max(v_cmd, -limits.max_vel), limits.max_vel)
    w_cmd = min(max(w_cmd, -limits.max_rot_vel), limits.max_rot_vel)
    v1, s = ramp(body.v, v_cmd, limits.trans_accel, limits.trans_decel, dt)
    w1, phi = ramp(body.w, w_cmd, limits.rot_accel, limits.rot_decel, dt)
    # Constant-curvature arc: chord length s * sinc(phi / 2) along theta + phi / 2.
    half = 0.5 * phi
    chord = s * (math.sin(half) / half if abs(half) > 1e-9 else 1.0 - half * half / 6.0)
    mid = body.theta + half
    dx = chord * math.cos(mid)
    dy = chord * math.sin(mid)
    x0, y0 = body.x, body.y
    step_len = abs(chord)
    reach = radius + CONTACT_SKIN + step_len
    seg = world.segments_near(x0, y0, reach)
    theta1 = wrap_angle(body.theta + phi)
    if seg[0].shape[0] == 0:
        return Body(x0 + dx, y0 + dy, theta1, v1, w1, False, 0, 0, s, phi)
    d0, qx, qy = _closest(seg, x0, y0)
    if float(d0.min()) > reach:  # nothing can be reached or touched this step
        return Body(x0 + dx, y0 + dy, theta1, v1, w1, False, 0, 0, s, phi)

    contact = d0 <= radius + CONTACT_SKIN
    any_contact = bool(contact.any())
    stalled = False
    tau = 1.0
    if step_len > 0.0:
        if any_contact:
            # Pushing into any touched wall blocks the translation (no sliding).
            push = (qx[contact] - x0) * dx + (qy[contact] - y0) * dy
            if float(push.max()) > 0.0:
                tau, stalled = 0.0, True
        if not stalled:
            sub = _subset(seg, ~contact) if any_contact else seg
            hit = time_of_impact(sub, x0, y0, dx, dy, radius + CONTACT_SKIN / 2.0)
            if hit <= 1.0:
                tau, stalled = max(0.0, hit - 1e-9), True
    if tau == 0.0 or step_len == 0.0:  # did not move: contacts unchanged
        x1, y1, touching = x0, y0, contact
    else:
        x1 = x0 + tau * dx
        y1 = y0 + tau * dy
        d1, qx, qy = _closest(seg, x1, y1)
        touching = d1 <= radius + CONTACT_SKIN
    if stalled:
        v1 = 0.0
        s = tau * s
    front = rear = 0
    if touching.any():
        bearings = np.arctan2(qy[touching] - y1, qx[touching] - x1) - theta1
        front, rear = bumper_bits(bearings)
    return Body(x1, y1, theta1, v1, w1, stalled, front, rear, s, phi)
