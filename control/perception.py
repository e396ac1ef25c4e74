"""Sonar-ring features for the fused navigator (paper Sec. III, docs/control-design.md §1.3, §1.5).

Pure Python scalars: 16-element work is faster without numpy. Robot frame: x forward, y left.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

from protocol.angles import wrap_angle as _wrap


class SonarPoseLike(Protocol):
    """Anything with x, y (m) and heading (rad), e.g. ``protocol.SonarPose``."""

    @property
    def x(self) -> float: ...
    @property
    def y(self) -> float: ...
    @property
    def heading(self) -> float: ...


# docs/control-design.md §1.5: the 8 front discs plus the two lateral rear discs (10 sonars,
# paper Sec. V).
PAPER_SONARS: tuple[int, ...] = (0, 1, 2, 3, 4, 5, 6, 7, 8, 15)


@dataclass(frozen=True, slots=True)
class PerceptionConfig:
    sonars: tuple[int, ...] = PAPER_SONARS  # indices used (paper: 10 of 16)
    r_max: float = 3.0  # m, readings clipped here
    wall_max: float = 1.5  # m, a lateral reading beyond this sees no wall
    phi_max: float = math.radians(45.0)  # wall-angle estimates beyond this are rejected
    corridor_min: float = 0.6  # m, corridor width range for CN context (robot: 0.5 m)
    corridor_max: float = 2.3
    obstacle_range: float = 1.0  # m, front clearance below this -> obstacle present
    opening_range: float = 2.0  # m, lateral reading beyond this -> opening on that side
    path_half: float = 0.3  # m, half-width of the swept path for the path clearance
    wall_agree: float = math.radians(12.0)  # max disagreement of wall directions
    wall_memory: int = 10  # samples the tracked wall direction is trusted without walls
    path_frame: bool = False  # measure the swept path along the tracked walls
    goal_cone: float = math.radians(45.0)  # half-angle of the goal-direction clearance
    goal_band: float = 0.3  # m: > 0 measures it along a band of this half-width (README)
    goal_behind: float = math.radians(135.0)  # goal bearings beyond this: nothing seen (0 m)
    # context hysteresis (control/README.md, Fig. 9 chatter): a wall becomes
    # a context after wall_on consecutive sweeps measure it and stays one through wall_off
    # sweeps that do not, with its last measured angle and distance (1/0: no hysteresis)
    wall_on: int = 1
    wall_off: int = 3


@dataclass(slots=True)
class Features:
    """Environment features of one sonar sweep (metres / radians)."""

    d_f: float  # front sonars' minimum (|heading| <= 15 deg)
    d_path: float  # front clearance: min range of echoes inside the swept path ahead
    path_angle: float  # heading of the path frame relative to the robot (rad)
    d_fl: float  # front-left / front-right diagonal clearance
    d_fr: float
    d_l: float  # raw lateral minima
    d_r: float
    width: float  # corridor width estimate (perpendicular distances if walls seen, else raw)
    wall_l: bool  # a straight wall is measurable on that side
    wall_r: bool
    phi_l: float  # robot heading relative to the wall direction (+ = towards left)
    phi_r: float
    dist_l: float  # perpendicular distance from the robot centre to the wall
    dist_r: float
    phi: float  # corridor: mean wall angle (eq. 2 state phi)
    x_tilde: float  # corridor: offset from the centre line, + = left (eq. 2 state x~)
    opening_l: bool
    opening_r: bool
    obstacle: bool
    min_range: float  # min over used sonars (safety index input)
    r: list[float]  # clipped ranges of the used sonars, ring order
    in_context: dict[str, bool] = field(default_factory=dict)
    meas_l: bool = False  # the wall measured in this sweep (wall_l/wall_r: with hysteresis)
    meas_r: bool = False
    d_goal: float = 3.0  # clearance toward the goal bearing (set by the navigator)


@dataclass(frozen=True, slots=True)
class _Ring:
    idx: tuple[int, ...]
    x: tuple[float, ...]
    y: tuple[float, ...]
    c: tuple[float, ...]
    s: tuple[float, ...]
    h: tuple[float, ...]
    front: tuple[int, ...]  # positions into idx
    front_l: tuple[int, ...]
    front_r: tuple[int, ...]
    lat_l: tuple[int, ...]  # ordered front to rear
    lat_r: tuple[int, ...]
    lateral_span: float  # y_left - y_right of the lateral discs
    rays: tuple[tuple[float, float, float, float], ...]  # (x, y, c, s) per disc, for zip(r, rays)


def _ring(poses: Sequence[SonarPoseLike], sonars: tuple[int, ...]) -> _Ring:
    x = tuple(poses[i].x for i in sonars)
    y = tuple(poses[i].y for i in sonars)
    h = tuple(poses[i].heading for i in sonars)
    c = tuple(math.cos(a) for a in h)
    s = tuple(math.sin(a) for a in h)
    deg = [math.degrees(a) for a in h]
    pos = range(len(sonars))
    lat_l = tuple(sorted((k for k in pos if abs(deg[k] - 90.0) < 5.0), key=lambda k: -x[k]))
    lat_r = tuple(sorted((k for k in pos if abs(deg[k] + 90.0) < 5.0), key=lambda k: -x[k]))
    if not lat_l or not lat_r:
        raise ValueError("sonar set needs lateral discs at +-90 deg on both sides")
    span = max(y[k] for k in lat_l) - min(y[k] for k in lat_r)
    return _Ring(
        idx=sonars,
        x=x,
        y=y,
        c=c,
        s=s,
        h=h,
        front=tuple(k for k in pos if abs(deg[k]) <= 15.0),
        front_l=tuple(k for k in pos if 15.0 < deg[k] < 75.0),
        front_r=tuple(k for k in pos if -75.0 < deg[k] < -15.0),
        lat_l=lat_l,
        lat_r=lat_r,
        lateral_span=span,
        rays=tuple(zip(x, y, c, s, strict=True)),
    )


class Perception:
    """Extracts :class:`Features` from a (16,) range array (metres)."""

    def __init__(self, sonar_poses: Sequence[SonarPoseLike], config: PerceptionConfig) -> None:
        self.cfg = config
        self.ring = _ring(sonar_poses, config.sonars)
        self.reset()

    def clearance_toward(self, r: list[float], bearing: float) -> float:
        """Free range toward a bearing (robot frame): min over the front-ring discs within
        goal_cone of the bearing clamped to +-90 deg (the used ring sees nothing behind)."""
        ring, cfg = self.ring, self.cfg
        b = max(-0.5 * math.pi, min(0.5 * math.pi, bearing))
        out = cfg.r_max
        if abs(bearing) > cfg.goal_behind:
            return 0.0
        if cfg.goal_band > 0.0:  # echoes inside the band swept toward b (like d_path)
            cb, sb = math.cos(b), math.sin(b)
            for d, (sx, sy, sc, ss) in zip(r, ring.rays, strict=True):
                if d < out:
                    px, py = sx + d * sc, sy + d * ss
                    lon = px * cb + py * sb
                    if lon > 0.0 and abs(py * cb - px * sb) <= cfg.goal_band:
                        out = min(out, lon)
            return out
        for k in range(len(r)):
            if ring.x[k] >= 0.0 and abs(ring.h[k] - b) <= cfg.goal_cone:
                out = min(out, r[k])
        return out

    def freer_side(self, r: list[float]) -> float:
        """+1 if the left half of the used ring sees more range than the right, else -1."""
        ring = self.ring
        left = sum((r[k] * ring.s[k] for k in range(len(r)) if ring.s[k] > 0.1), 0.0)
        right = -sum((r[k] * ring.s[k] for k in range(len(r)) if ring.s[k] < -0.1), 0.0)
        return 1.0 if left >= right else -1.0

    def reset(self) -> None:
        self.psi: float | None = None  # world heading of the tracked walls (odometry frame)
        self.psi_age = 0
        # per side (left, right): [sweeps on, sweeps off, held, phi, dist]
        self._held: list[list[float]] = [[0, 0, 0, 0.0, 0.0], [0, 0, 0, 0.0, 0.0]]

    def _hold(self, side: int, seen: bool, phi: float, dist: float) -> tuple[bool, float, float]:
        """Context hysteresis (wall_on / wall_off) for one side's wall."""
        h = self._held[side]
        cfg = self.cfg
        if seen:
            h[0] += 1
            h[1] = 0
            h[3], h[4] = phi, dist
            if h[0] >= cfg.wall_on:
                h[2] = 1
            return bool(h[2]), phi, dist
        h[0] = 0
        h[1] += 1
        if h[2] and h[1] > cfg.wall_off:
            h[2] = 0
        if h[2]:
            return True, h[3], h[4]
        return False, phi, dist

    def _track(
        self, wall_l: bool, phi_l: float, wall_r: bool, phi_r: float, theta: float | None
    ) -> tuple[bool, bool, float]:
        """Wall tracker (PROPOSAL): both sides must agree on the wall direction, and a side
        that disagrees with the recently tracked direction (its echoes hit another surface,
        e.g. an obstacle face) is dropped. Returns (wall_l, wall_r, path angle, robot frame)."""
        tol = self.cfg.wall_agree
        if wall_l and wall_r and abs(phi_l - phi_r) > tol:
            if self.psi is None or theta is None:
                wall_l = wall_r = False
            elif abs(_wrap(theta - phi_l - self.psi)) <= abs(_wrap(theta - phi_r - self.psi)):
                wall_r = False
            else:
                wall_l = False
        if theta is not None and self.psi is not None and self.psi_age <= self.cfg.wall_memory:
            if wall_l and abs(_wrap(theta - phi_l - self.psi)) > tol:
                wall_l = False
            if wall_r and abs(_wrap(theta - phi_r - self.psi)) > tol:
                wall_r = False
        if wall_l or wall_r:
            pa = 0.5 * (phi_l + phi_r) if wall_l and wall_r else (phi_l if wall_l else phi_r)
            if theta is not None:
                self.psi, self.psi_age = _wrap(theta - pa), 0
            return wall_l, wall_r, pa
        self.psi_age += 1
        if theta is not None and self.psi is not None and self.psi_age <= self.cfg.wall_memory:
            return False, False, _wrap(theta - self.psi)
        return False, False, 0.0

    def _wall(self, r: list[float], lat: tuple[int, ...], left: bool) -> tuple[bool, float, float]:
        """Wall line through the echo points of the front- and rear-most lateral discs.

        Returns (valid, phi, perpendicular distance); phi > 0 = heading towards the left.
        """
        ring, cfg = self.ring, self.cfg
        if len(lat) < 2:
            return False, 0.0, r[lat[0]] + abs(ring.y[lat[0]])
        a, b = lat[0], lat[-1]
        if r[a] > cfg.wall_max or r[b] > cfg.wall_max:
            return False, 0.0, min(r[a], r[b]) + abs(ring.y[a])
        ax, ay = ring.x[a] + r[a] * ring.c[a], ring.y[a] + r[a] * ring.s[a]
        bx, by = ring.x[b] + r[b] * ring.c[b], ring.y[b] + r[b] * ring.s[b]
        dx, dy = ax - bx, ay - by
        psi = math.atan2(dy, dx)  # wall direction in the robot frame
        phi = -psi
        norm = math.hypot(dx, dy)
        dist = abs(ax * dy - ay * dx) / norm  # distance from origin to the line
        if abs(phi) > cfg.phi_max:
            return False, 0.0, dist
        return True, phi, dist

    def features(self, ranges: Sequence[float], theta: float | None = None) -> Features:
        cfg, ring = self.cfg, self.ring
        rmax = cfg.r_max
        r: list[float] = []
        for i in ring.idx:  # (a plain loop: cheaper than a comprehension on 10 items)
            d = float(ranges[i])
            r.append(rmax if rmax < d else d)  # min(d, rmax)
        at = r.__getitem__  # min/max over map(at, group): no per-group comprehension frame
        d_f = min(map(at, ring.front), default=rmax)
        d_fl = min(map(at, ring.front_l), default=rmax)
        d_fr = min(map(at, ring.front_r), default=rmax)
        d_l = min(map(at, ring.lat_l))
        d_r = min(map(at, ring.lat_r))
        wall_l, phi_l, dist_l = self._wall(r, ring.lat_l, True)
        wall_r, phi_r, dist_r = self._wall(r, ring.lat_r, False)
        wall_l, wall_r, path_angle = self._track(wall_l, phi_l, wall_r, phi_r, theta)
        meas_l, meas_r = wall_l, wall_r
        wall_l, phi_l, dist_l = self._hold(0, wall_l, phi_l, dist_l)
        wall_r, phi_r, dist_r = self._hold(1, wall_r, phi_r, dist_r)
        if not cfg.path_frame:
            path_angle = 0.0
        cp, sp = math.cos(path_angle), math.sin(path_angle)
        d_path = rmax
        ph = cfg.path_half
        for d, (sx, sy, sc, ss) in zip(r, ring.rays, strict=True):
            if d < d_path:
                px, py = sx + d * sc, sy + d * ss
                if px * cp - py * sp > 0.0 and abs(px * sp + py * cp) <= ph:
                    d_path = d
        if wall_l and wall_r:
            width = dist_l + dist_r
            phi = 0.5 * (phi_l + phi_r)
        else:
            width = d_l + d_r + ring.lateral_span  # docs/control-design.md §1.1 W
            phi = phi_l if wall_l else phi_r
        x_tilde = 0.5 * (dist_r - dist_l)
        corridor = wall_l and wall_r and cfg.corridor_min < width < cfg.corridor_max
        obstacle = d_path < cfg.obstacle_range
        # Sec. IV: a controller is in context when its state variables are measurable
        # (GS: odometry is always available; OA: always kept active)
        in_context = {"CN": corridor, "WF_L": wall_l, "WF_R": wall_r, "GS": True, "OA": True}
        opening_l = max(map(at, ring.lat_l)) > cfg.opening_range
        opening_r = max(map(at, ring.lat_r)) > cfg.opening_range
        return Features(
            d_f=d_f,
            d_path=d_path,
            path_angle=path_angle,
            d_fl=d_fl,
            d_fr=d_fr,
            d_l=d_l,
            d_r=d_r,
            width=width,
            wall_l=wall_l,
            wall_r=wall_r,
            phi_l=phi_l,
            phi_r=phi_r,
            dist_l=dist_l,
            dist_r=dist_r,
            phi=phi,
            x_tilde=x_tilde,
            opening_l=opening_l,
            opening_r=opening_r,
            obstacle=obstacle,
            min_range=min(r),
            r=r,
            in_context=in_context,
            meas_l=meas_l,
            meas_r=meas_r,
        )
