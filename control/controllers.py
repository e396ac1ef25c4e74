"""The four controllers of paper Sec. III, each with its Lyapunov energy (eqs. 5, 7, 8).

All share ``compute(features, pose, goal, dt) -> ControlOutput``. Robot speed u is the paper's
300 mm/s (Sec. V) for every controller; every omega is bounded (|w| <= w_max).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from protocol.angles import wrap_angle as wrap

from .perception import Features, Perception

Pose = tuple[float, float, float]
Point = tuple[float, float]


def sat(v: float, lim: float) -> float:
    return lim if v > lim else -lim if v < -lim else v


def sinc(phi: float) -> float:
    """sin(phi)/phi, 1 at 0 (docs/control-design.md §1.3)."""
    return 1.0 - phi * phi / 6.0 if abs(phi) < 1e-4 else math.sin(phi) / phi


@dataclass(slots=True)
class ControlOutput:
    u: float
    w: float
    energy: float


class Controller(Protocol):
    name: str

    def reset(self) -> None: ...
    def compute(self, f: Features, pose: Pose, goal: Point, dt: float) -> ControlOutput: ...


@dataclass(frozen=True, slots=True)
class CorridorGains:
    """Eq. 3 gains; |w| <= k1 + k2*u (Sec. III-A). docs/control-design.md §1.3 PROPOSAL values."""

    k1: float = 0.5  # rad/s
    a1: float = 0.5  # rad
    k2: float = 1.0  # rad/m
    a2: float = 0.25  # m
    u: float = 0.3  # m/s (Sec. V)


def corridor_law(phi: float, xt: float, g: CorridorGains) -> tuple[float, float]:
    """Eq. 3: w = -k1(phi) phi - k2(x~) x~ u sin(phi)/phi, with eq. 5 energy in closed form."""
    w = -g.k1 / (g.a1 + abs(phi)) * phi - g.k2 / (g.a2 + abs(xt)) * xt * g.u * sinc(phi)
    return w, corridor_energy(phi, xt, g)


def corridor_energy(phi: float, xt: float, g: CorridorGains) -> float:
    """Eq. 5 with k2(eta) = k2/(a2+|eta|): phi^2/2 + k2(|x~| - a2 ln(1 + |x~|/a2))."""
    ax = abs(xt)
    return 0.5 * phi * phi + g.k2 * (ax - g.a2 * math.log1p(ax / g.a2))


class CorridorController:
    """Sec. III-A: keep the centre line of a corridor (state x~, phi from both walls)."""

    name = "CN"

    def __init__(self, gains: CorridorGains = CorridorGains()) -> None:
        self.g = gains

    def reset(self) -> None:
        pass

    def compute(self, f: Features, pose: Pose, goal: Point, dt: float) -> ControlOutput:
        w, v = corridor_law(f.phi, f.x_tilde, self.g)
        return ControlOutput(self.g.u, w, v)


class WallFollower:
    """Sec. III-B: eq. 3 with x~ -> d~, the offset (+ = left) from a line d_wall off the wall."""

    def __init__(self, side: str, gains: CorridorGains = CorridorGains(), d_wall: float = 0.7):
        if side not in ("L", "R"):
            raise ValueError("side must be 'L' or 'R'")
        self.side = side
        self.name = "WF_" + side
        self.g = gains
        self.d_wall = d_wall

    def reset(self) -> None:
        pass

    def compute(self, f: Features, pose: Pose, goal: Point, dt: float) -> ControlOutput:
        if self.side == "L":
            phi, dt_ = f.phi_l, self.d_wall - f.dist_l
        else:
            phi, dt_ = f.phi_r, f.dist_r - self.d_wall
        w, v = corridor_law(phi, dt_, self.g)
        return ControlOutput(self.g.u, w, v)


@dataclass(frozen=True, slots=True)
class GoalGains:
    """Sec. III-C, saturated (docs/control-design.md §1.4): u = u_max tanh(k_rho rho) c(alpha).

    c = cos(alpha) (paper), (1 + cos(alpha))/2 or 1: with w = k_a alpha + u sin(alpha)/rho,
    alpha' = -k_a alpha holds for any u >= 0, and V' = -rho u cos(alpha) - k_a alpha^2 < 0
    while rho < k_a alpha^2 / (u |cos alpha|): rho < 66 m ("half"), 25 m ("const") at
    u = 0.3 m/s. The robot keeps moving forward while turning to the goal.
    """

    u_max: float = 0.3  # m/s
    k_rho: float = 5.0  # 1/m ; k_u = u_max * k_rho near the goal (README: 1 -> 3 -> 5)
    speed_law: str = "const"  # "cos" (paper), "half" = (1 + cos a)/2, "const" (README)
    k_alpha: float = 1.0  # 1/s (the paper's alpha gain is exactly 1)
    w_max: float = 1.0  # rad/s
    forward_only: bool = True  # no reversing: the sonars look forward


def goal_polar(pose: Pose, goal: Point) -> tuple[float, float]:
    """(rho, alpha) of Fig. 2."""
    dx, dy = goal[0] - pose[0], goal[1] - pose[1]
    return math.hypot(dx, dy), wrap(math.atan2(dy, dx) - pose[2])


class GoalSeeker:
    """Sec. III-C: w = k_a alpha + u_max tanh(k rho)/rho sin(a) cos(a) => alpha' = -k_a alpha."""

    name = "GS"

    def __init__(self, gains: GoalGains = GoalGains()) -> None:
        self.g = gains

    def reset(self) -> None:
        pass

    def compute(self, f: Features | None, pose: Pose, goal: Point, dt: float) -> ControlOutput:
        g = self.g
        rho, a = goal_polar(pose, goal)
        th = math.tanh(g.k_rho * rho)
        ca, sa = math.cos(a), math.sin(a)
        if g.speed_law == "cos":
            c = ca
        elif g.speed_law == "half":
            c = 0.5 * (1.0 + ca)
        else:  # "const"
            c = 1.0
        u = g.u_max * th * c
        if g.forward_only and u < 0.0:
            u = 0.0
        # w = k_a alpha + u sin(alpha)/rho  =>  alpha' = -k_a alpha (Sec. III-C)
        w = g.k_alpha * a + (u * sa / rho if rho > 1e-9 else 0.0)
        return ControlOutput(u, sat(w, g.w_max), 0.5 * (rho * rho + a * a))  # eq. 7


@dataclass(frozen=True, slots=True)
class ImpedanceGains:
    """Sec. III-D / docs/control-design.md §1.2 PROPOSAL (force law, stiffness, local goal)."""

    u_max: float = 0.3
    l0: float = 1.0  # m, local goal ahead (Sec. III-D)
    d_max: float = 1.5  # m, force starts
    d_min: float = 0.3  # m, force saturates
    path_half: float = 0.25  # m, echo points this close to the motion line push fully
    path_fade: float = 0.45  # m, ... and not at all beyond this
    cos_slow: bool = True  # u ~ cos(alpha) while steering (docs/control-design.md §1.2 step 4)
    radius: float = 0.25  # m, robot disc
    ahead: float = 0.1  # m, echoes beyond this x count for the speed cap
    stop_range: float = 0.04  # m, body clearance of the closest echo ahead: stop ...
    slow_range: float = 0.12  # m, ... full speed beyond this
    brake_decel: float = 0.0  # m/s^2: > 0 uses u <= sqrt(2 a c) instead of the ramp (README)
    cap_half: float = 0.15  # m, echoes this close to the motion line feed the range cap
    stop_band: float = 0.15  # m, range of the closest in-path echo: stop ...
    slow_band: float = 0.5  # m, ... full speed beyond this (slow_band <= stop_band: off)
    brake_half: float = 0.3  # m, only echoes this close to the motion line brake (F_t)
    behind: float = -0.05  # m, echo points behind this x are ignored
    f_max: float = 1.0
    quadratic: bool = False
    use_max: bool = False  # Balch: max magnitude instead of sum
    k_t: float = 16.0  # stiffness along motion (README: 1 -> 16, braking mostly via cos)
    k_r: float = 1.5  # stiffness normal to motion (README: 0.8 -> 1.5)
    tau: float = 0.3  # s, B/K of the dynamic impedance (0 = static)
    x_min: float = 0.2  # m, local goal never behind the robot
    k_alpha: float = 1.0
    w_max: float = 1.0
    sideways: bool = True  # F_r = m * side (full lateral push) instead of m * p_y/|p|
    centre_band: float = 0.12  # m, echoes this close to the motion line push to the freer side
    side_hold: float = 1.0  # s, the chosen free side is kept this long (no flip-flop)
    wall_ahead: bool = False  # path echoes on both sides of the motion line = a surface across
    # the path (wall ahead, L-corner): all of them push to the freer side, not away (README)
    goal_side: float = 1.0  # m: the free side is the goal side if its lateral disc sees this
    # far (0 = off); else the side with more range


class ImpedanceAvoider:
    """Sec. III-D: fictitious forces shift the local goal; eq. 8 energy alpha^2/2."""

    name = "OA"

    def __init__(self, perception: Perception, gains: ImpedanceGains = ImpedanceGains()) -> None:
        self.g = gains
        self.perception = perception
        self.ring = perception.ring
        self.reset()

    def reset(self) -> None:
        self.sx = self.sy = 0.0
        self.closest = self.in_band = math.inf
        self.side = 0.0  # +1 left, -1 right, 0 undecided
        self.side_age = math.inf
        self.alpha = 0.0  # goal bearing (Fig. 2), for the goal-side escape

    def _free_side(self, r: list[float]) -> float:
        """+1 if the left half of the ring is freer than the right, else -1 (held)."""
        ring = self.ring
        a, g = self.alpha, self.g
        if g.goal_side > 0.0 and abs(a) > 0.35:  # goal off to one side: escape there if open
            lat = ring.lat_l if a > 0.0 else ring.lat_r
            if max(r[k] for k in lat) >= g.goal_side:  # overrides a held side: an opening
                self.side = 1.0 if a > 0.0 else -1.0  # on the goal side appeared
                self.side_age = 0.0
                return self.side
        if self.side != 0.0 and self.side_age <= self.g.side_hold:
            return self.side
        self.side = self.perception.freer_side(r)
        self.side_age = 0.0
        return self.side

    def forces(self, r: list[float], path_angle: float = 0.0) -> tuple[float, float]:
        """(F_t, F_r): repulsive force along / normal to the motion (robot frame).

        Each echo point p_j pushes along -p_j/|p_j| with a magnitude ramping up as the range
        falls from d_max to d_min, weighted by how far p_j lies inside the swept path ahead
        (|p_y| < path_half), so walls parallel to the motion do not push (PROPOSAL)."""
        g, ring = self.g, self.ring
        ft = fr = 0.0
        mx = 0.0
        span = g.d_max - g.d_min
        fade = g.path_fade - g.path_half
        cp, sp = math.cos(path_angle), math.sin(path_angle)
        closest = in_band = math.inf
        across = False
        if g.wall_ahead:  # echoes inside the swept path on both sides of the motion line
            lo = hi = False
            for d, (sx, sy, sc, ss) in zip(r, ring.rays, strict=True):
                if d >= g.d_max:
                    continue
                px = sx + d * sc
                py = sy + d * ss
                if px * cp - py * sp < g.ahead:
                    continue
                yl = px * sp + py * cp
                if abs(yl) < g.path_half:
                    lo, hi = lo or yl < 0.0, hi or yl >= 0.0
            across = lo and hi
        d_max, ahead, radius, behind = g.d_max, g.ahead, g.radius, g.behind
        path_half, path_fade, hypot = g.path_half, g.path_fade, math.hypot
        for d, (sx, sy, sc, ss) in zip(r, ring.rays, strict=True):
            if d >= d_max:
                continue
            px = sx + d * sc
            py = sy + d * ss
            if px > ahead:  # body clearance of echoes ahead of the lateral discs
                closest = min(closest, hypot(px, py) - radius)
            lon = px * cp - py * sp  # the echo point in the path frame
            if lon < behind:
                continue
            yl = px * sp + py * cp
            lat = abs(yl)  # offset from the path line
            if lat >= path_fade:
                continue
            m = min((d_max - d) / span, 1.0)
            if g.quadratic:
                m *= m
            if lat > path_half:
                m *= (path_fade - lat) / fade
            m *= g.f_max
            n = hypot(lon, yl)
            if lat < g.brake_half:  # only echoes on a collision course brake
                ft -= m * lon / n
            if lat < g.cap_half:
                in_band = min(in_band, d)
            if not g.sideways:
                fr -= m * yl / n
            elif lat < g.centre_band or (across and lat < path_half):
                # (nearly) head-on, or a surface across the path: towards the freer side
                fr += m * self._free_side(r)
            else:
                fr -= m * (1.0 if yl > 0.0 else -1.0)
            mx = max(mx, m)
        self.closest = closest
        self.in_band = in_band
        if g.use_max:
            n = math.hypot(ft, fr)
            if n > 1e-9:
                ft, fr = ft * mx / n, fr * mx / n
        return ft, fr

    def compute(self, f: Features, pose: Pose, goal: Point, dt: float) -> ControlOutput:
        self.alpha = goal_polar(pose, goal)[1]
        return self.compute_ranges(f.r, dt, f.path_angle)

    def compute_ranges(
        self, ranges: list[float], dt: float, path_angle: float = 0.0
    ) -> ControlOutput:
        g = self.g
        ft, fr = self.forces(ranges, path_angle)
        self.side_age += dt
        if ft < 0.0:
            self.side_age = min(self.side_age, 0.0)  # obstacle present: keep the side
        tx, ty = ft / g.k_t, fr / g.k_r  # static impedance K s = F
        if g.tau > 0.0:  # B s' + K s = F  (first order, time constant B/K)
            a = min(dt / g.tau, 1.0)
            self.sx += a * (tx - self.sx)
            self.sy += a * (ty - self.sy)
        else:
            self.sx, self.sy = tx, ty
        px = max(g.l0 + self.sx, g.x_min)
        py = self.sy
        alpha = math.atan2(py, px)
        u = g.u_max * min(math.hypot(px, py) / g.l0, 1.0)
        if g.cos_slow:
            u *= math.cos(alpha)
        # speed cap from the smallest body clearance of an echo ahead (PROPOSAL, README)
        if g.brake_decel > 0.0:  # stop within the clearance at brake_decel: u <= sqrt(2 a c)
            u = min(u, math.sqrt(2.0 * g.brake_decel * max(self.closest - g.stop_range, 0.0)))
        else:
            u *= min(max((self.closest - g.stop_range) / (g.slow_range - g.stop_range), 0.0), 1.0)
        if g.slow_band > g.stop_band:  # ... and from the closest in-path echo range
            u *= min(max((self.in_band - g.stop_band) / (g.slow_band - g.stop_band), 0.0), 1.0)
        w = sat(g.k_alpha * alpha, g.w_max)
        return ControlOutput(max(u, 0.0), w, 0.5 * alpha * alpha)  # eq. 8
