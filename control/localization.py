"""Odometry corrections from walls (PROPOSAL, not in the paper; docs/localization.md).

The paper compensates odometric error with a tolerance circle around the goal (Sec. V,
Fig. 10). Here the odometry increments are re-integrated with a heading corrected from the
directions of straight walls: indoor walls mostly run along a few directions (a "Manhattan
world", modulo ``grid`` = 90 deg). Nothing is assumed about the start heading: the building's
directions are *learned* as landmarks (``_Direction``): a direction is established only after
``dir_fits`` consistent wall fits over ``dir_travel`` metres, one straight wall among them, and
its reference value carries the heading uncertainty of the moment it was established. Later
fits of a wall within ``snap_tol`` and ``new_dir_k`` sigma of an established direction correct
the heading through a Kalman filter (heading error, drift per metre, rotation scale), checked
against odometry's own uncertainty (the guard: a correction the odometry model calls
implausible is dropped); a fit further off is evidence for another direction. The wall angle
comes from every disc that sees the wall (``WallFit``); the distance scale from straight runs
towards or away from a square surface (the +-10 and +-170 deg disc pairs). Every correction
has a switch in ``HeadingFixConfig``; the pose covariance (x, y, theta) is carried throughout.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

from protocol.angles import wrap_angle as _wrap

from .diag import HeadingFixState
from .perception import SonarPoseLike
from .sonar_beam import beam_model

Pose = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class HeadingFixConfig:
    enabled: bool = True
    snap_tol: float = math.radians(12.0)  # a wall this close to an established direction fixes
    # learned building directions (docs/localization.md): a candidate direction (mod grid)
    # becomes a reference after dir_fits fits within dir_tol of its mean over dir_travel m
    dir_fits: int = 6
    # None: per sonar model (_MODEL_FIT). A window narrow for the fits' noise keeps whichever
    # side of the truth the first fit fell on: polaroid's two-disc fits (sd 4-5 deg, about a
    # quarter gross outliers) set references 2-3 deg off with 4 deg (control/README, round 8)
    dir_tol: float | None = None
    # ... and a candidate's fit further from their mean than dir_clip of its own sd (fit and
    # heading at the fit) is dropped as well: near a corner a few fits run 3-5 deg off the
    # wall and pulled a first reference 1.5 deg off (control/README, seventeenth round)
    dir_clip: float = 3.0
    dir_travel: float = 0.5  # m of odometric travel between the first and the last fit ...
    dir_turn: float = math.radians(20.0)  # ... or this much turning (the wall seen by other discs)
    dir_expire: float = 4.0  # m: a candidate not established within this is dropped
    dir_max: int = 4  # established directions kept (the first ones: smallest variance)
    # building evidence (docs/localization.md, "Clutter"): a building's walls run along a few
    # directions, an obstacle field's faces every way. A candidate becomes a reference only if
    # it holds dir_share of the fits over the last dir_expire m, and fixes apply only while
    # fix_share of the recent fits (an average over share_fits) lie along a reference
    # (measured per run, cone: 0.80-0.94 in our buildings, 0.20-0.48 in clutter halls).
    # None: per sonar model (_MODEL_FIT)
    building_evidence: bool = True
    dir_share: float | None = None
    fix_share: float | None = None
    share_fits: int = 30
    # ... and one straight wall among its fits seen over dir_travel: fits on one line (the
    # same direction mod 180 deg within dir_tol, offsets within dir_line_tol m). A fit across
    # two walls near an obtuse corner has a steady angle but a moving offset (control/README,
    # ninth round). None: off
    dir_line_tol: float | None = 0.1
    gain: float = 0.05  # complementary-filter gain per wall measurement (drift_cal off)
    # heading drift calibration (PROPOSAL, README): a 2-state Kalman filter on (heading
    # error, heading drift per metre) fed by the wall fixes; the drift estimate is removed from
    # every odometry step, so the heading stays right between walls. Off: the filter above.
    drift_cal: bool = True
    wall_sigma: float = math.radians(6.0)  # rad, wall-direction noise (measured: ~5-6 deg)
    heading_q: float = 1e-4  # rad^2 per m travelled (README: 9.2e-4 before wall_fit)
    turn_q: float = 5e-5  # rad^2 per rad turned (random walk; the systematic part: rot_sigma)
    drift_sigma: float = math.radians(0.5)  # rad/m, prior std of the heading drift
    # rotation scale (wheelbase error): every turn dth adds k * dth to the heading error; k is
    # a third state of the heading filter (prior sd rot_sigma), learned from the fixes
    rot_sigma: float = 0.025
    # a measured rotation factor (odometric / true rotation, control/calibration.py: a spin in
    # place) divides every odometric turn; the filter's rotation state then holds only the
    # calibration's residual, prior sd rot_sigma_calibrated (measured: within 0.3 %)
    rotation_factor: float | None = None
    rot_sigma_calibrated: float = 0.004
    # the odometry's other systematic errors, measured on this robot: the heading drift per
    # metre (rad/m, removed from every step) and the wheel-scale factor (odometric / true
    # distance, dividing every step); the filter's drift and scale states then hold only the
    # residuals (prior sd drift_sigma_calibrated, scale_sigma_calibrated)
    drift_rate: float | None = None
    drift_sigma_calibrated: float = math.radians(0.05)
    distance_factor: float | None = None
    scale_sigma_calibrated: float = 0.003
    rot_bounds: float = 0.08
    drift_bounds: float = math.radians(3.0)  # rad/m
    grid: float = 0.5 * math.pi
    # distance scale from a surface ahead (PROPOSAL): while the two +-10 deg discs agree on
    # a surface square to a straight motion, range r falls by the TRUE distance, so the slope
    # of r against the odometric distance s gives the wheel-scale error (least squares per
    # run, pooled over runs, shrunk to 1 by a prior); the heading-corrected path is rescaled.
    scale_fix: bool = True
    scale_agree: tuple[float, float] = (0.02, 0.01)  # |s3 - s4| < a + b * range (README)
    scale_range: tuple[float, float] = (0.5, 4.5)  # m, usable front ranges
    scale_jump: float = 0.2  # m, |r - predicted| beyond this: another surface, run ends
    scale_turn: float = math.radians(8.0)  # heading change that ends a run
    scale_skip: int = 4  # rejected samples tolerated inside a run
    scale_min_run: float = 1.0  # m, shorter runs are discarded
    scale_prior: float = 10.0  # m^2 of S_xx pseudo-data at slope 1
    scale_bounds: tuple[float, float] = (0.94, 1.06)
    # wall angle for the fix from every disc that sees the wall (PROPOSAL, README): echo
    # points placed where a cone-min sonar return from a plane comes from (the ray of the
    # cone closest to the wall normal, Leonard & Durrant-Whyte's "region of constant depth"),
    # fitted by least squares. The oblique +-50/130 deg discs widen the baseline from 0.23 m
    # to about 1 m. Off: the lateral pair's angle (perception) with wall_sigma.
    wall_fit: bool | None = None  # None: per sonar model (_MODEL_FIT)
    # half-angle of the lobe an echo can come from; None: the sonar model's (control/sonar_beam)
    fit_cone: float | None = None
    fit_bearing: tuple[float, float] = (math.radians(40.0), math.radians(140.0))  # |disc heading|
    fit_range: float = 2.0  # m, longer returns are not used
    fit_gate: float = 0.035  # m, + fit_gate_rel * range: residual beyond which a point is dropped
    fit_gate_rel: float = 0.02
    range_sigma: tuple[float, float] = (0.01, 0.01)  # m + fraction of range (sonar noise)
    # floor on a fit's angle std (model error); None: per sonar model (_MODEL_FIT, measured on
    # a straight wall at 0-40 deg: cone 0.7-2 deg, ray 0.02 deg, polaroid 5 deg)
    fit_min_sigma: float | None = None
    fit_min_discs: int | None = None  # discs that must see the wall; None: per sonar model
    innovation_gate: float = 3.0  # a scale run further than this many std is dropped
    # a wall further than new_dir_k std from its nearest reference is evidence for another
    # direction, not a fix: diagonal buildings have directions 7-11 deg apart, and the first
    # one learned captured its neighbour's walls (control/README, ninth round)
    new_dir_k: float = 2.0
    # fits are honest only near the robot's heading (docs/localization.md): a wall at phi
    # has its variance scaled by 1 + (phi / fit_phi)^6 (measured: sd 0.7 deg up to 25 deg,
    # 2 deg at 30-40 deg) and none past fit_phi_max; none while turning faster than fit_turn
    # (a real ring fires its discs in sequence)
    fit_phi: float = math.radians(25.0)
    fit_phi_max: float = math.radians(40.0)
    fit_turn: float = 0.8  # rad/s
    # the guard: a fix may not take the heading further from raw odometry's than guard_k
    # standard deviations of odometry's own heading error (docs/localization.md)
    guard_k: float = 3.0
    max_step: float = 1.0  # m: a longer odometry increment is a new frame (reset, not motion)
    front_fit: bool = True  # also fit a wall ahead (the +-10/30/50 deg discs) when no side fits
    dir_info: float = math.radians(1.0)  # a reference needs the fits' combined sd below this
    scale_floor: float = 0.004  # sd of the scale after any number of runs (model error)
    # pose covariance (docs/localization.md): odometry's random error per metre travelled
    # (m^2/m, along and across the motion) and the wheel-scale error's prior sd (systematic: it
    # grows with the displacement from the start, shrunk by the scale fix's evidence)
    walk_var: float = 0.003**2
    scale_sigma: float = 0.015
    # wall angle from a side disc's range along a straight run (PROPOSAL, docs/localization.md):
    # a straight wall at phi to the motion changes the +-90 deg disc's range by sin(phi) per
    # metre (the perpendicular distance, whatever the lobe: the normal is inside it), so the
    # slope of range against odometric travel over side_window m gives phi with ~0.5 deg sd
    # (range noise over a metre) where one sweep's fit gives 1-5 deg
    side_fit: bool | None = None  # None: per sonar model (_MODEL_FIT)
    side_window: float = 1.0
    side_turn: float = math.radians(10.0)  # heading change that ends a run
    side_jump: tuple[float, float] = (0.08, 0.03)  # m + fraction of range: another surface
    side_min_sigma: float = math.radians(0.3)  # floor on the fit's sd (wall, odometry)


_Disc = tuple[int, float, float, float, tuple[float, float], tuple[float, float]]
_Fit = tuple[float, float, float, float]  # WallFit.fit: phi, variance, the wall's foot (x, y)
_Line = tuple[float, float, float]  # a fit's wall: direction mod pi, offset, travel at the fit
# a candidate's fit: direction, fit variance, heading variance, odometric turn and travel at it
_DirFit = tuple[float, float, float, float, float]
# Per sonar model, for the HeadingFixConfig fields left None (docs/localization.md): a
# straight wall at 0-40 deg, noise on, measured the fit's sd at cone 0.7-2 deg, ray 0.02 deg;
# on polaroid only the two 90 deg discs echo from a wall near the heading (sd 5.2 deg, unbiased
# when placed along the normal; the pair's axis placement was biased by 1-2 deg past 15 deg)
_MODEL_FIT: dict[str, dict[str, Any]] = {
    "cone": {
        "wall_fit": True,
        "side_fit": False,
        "fit_min_sigma": math.radians(1.0),
        "fit_min_discs": 3,
        "dir_tol": math.radians(4.0),
        "dir_share": 0.5,
        "fix_share": 0.7,
    },
    "ray": {
        "wall_fit": True,
        "side_fit": False,
        "fit_min_sigma": math.radians(0.5),
        "fit_min_discs": 3,
        "dir_tol": math.radians(4.0),
        "dir_share": 0.5,
        "fix_share": 0.7,
    },
    "polaroid": {
        "wall_fit": True,
        "side_fit": True,
        "fit_min_sigma": math.radians(5.0),
        "fit_min_discs": 2,
        "dir_tol": math.radians(8.0),
        # about a quarter of the two-disc fits are gross outliers even along a wall: the
        # shares scaled by the inliers' 0.7 (control/README, sixteenth round)
        "dir_share": 0.35,
        "fix_share": 0.5,
    },
}


@dataclass(frozen=True, slots=True)
class OdometryCalibration:
    """A robot's systematic odometry errors (``HeadingFixConfig``: rotation_factor,
    drift_rate, distance_factor) with their sds (the ``*_sigma_calibrated`` fields)."""

    rotation_factor: float  # odometric / true turn
    drift_rate: float  # rad of heading drift per metre
    distance_factor: float  # odometric / true distance
    rot_sigma: float
    drift_sigma: float  # rad/m
    scale_sigma: float

    def config(self, cfg: HeadingFixConfig) -> HeadingFixConfig:
        """``cfg`` calibrated with these."""
        return replace(
            cfg,
            rotation_factor=self.rotation_factor,
            drift_rate=self.drift_rate,
            distance_factor=self.distance_factor,
            rot_sigma_calibrated=self.rot_sigma,
            drift_sigma_calibrated=self.drift_sigma,
            scale_sigma_calibrated=self.scale_sigma,
        )


# floors on a learned calibration's sds (rotation scale, drift rad/m): the filter's
# posterior after one run is over-confident (correlated fits)
_CAL_FLOOR = (0.004, math.radians(0.05))

_MAX_LINES = 64  # walls a candidate remembers (line_support: one pass per fit)
_MAX_RECENT = 128  # fits the building evidence remembers (dir_share: dir_expire m at 10 Hz)


def _wrap_grid(a: float, grid: float) -> float:
    """``a`` wrapped into [-grid/2, grid/2)."""
    return (a + 0.5 * grid) % grid - 0.5 * grid


class _Direction:
    """A building direction (mod grid) in the estimate frame: a candidate until enough
    consistent fits confirm it, then a fixed reference with the variance it was set with."""

    __slots__ = (
        "beta", "established", "fits", "lines", "s0", "s1", "shared", "th0", "turn", "var"
    )  # fmt: skip

    def __init__(self, fit: _DirFit, th: float, line: _Line | None = None) -> None:
        psi, r, hh, _, s = fit
        self.lines: deque[_Line] = deque(maxlen=_MAX_LINES)  # the fits' walls (the newest)
        if line is not None:
            self.lines.append(line)
        self.fits: list[_DirFit] = [fit]
        self.beta = psi
        self.var = r + hh
        self.shared = hh  # heading variance the reference inherits (a floor for the heading's)
        self.s0 = self.s1 = s
        self.th0 = th  # heading at the first fit
        self.turn = 0.0  # rad, largest heading change since the first fit
        self.established = False

    def add(self, fit: _DirFit, th: float, grid: float, line: _Line | None = None) -> None:
        if line is not None:
            self.lines.append(line)
        # unwrap next to the current mean, then the inverse-variance weighted mean
        self.fits.append((self.beta + _wrap_grid(fit[0] - self.beta, grid), *fit[1:]))
        self._mean()
        self.s1 = fit[4]
        self.turn = max(self.turn, abs(_wrap(th - self.th0)))

    def _weights(self) -> list[float]:
        """Each fit's weight in the mean: its fit and heading variance, inverted."""
        return [1.0 / (f[1] + f[2]) for f in self.fits]

    def _mean(self) -> None:
        w = self._weights()
        num = sum((f[0] * wi for f, wi in zip(self.fits, w, strict=True)), 0.0)
        self.beta = num / sum(w, 0.0)

    def line_support(self, line: _Line, tol: float, offset_tol: float) -> float:
        """Travel (m) between the first and the last fit on ``line``'s wall: direction (mod
        pi) within ``tol``, offset within ``offset_tol`` (the offset's sign flips with the
        direction across 0 / pi)."""
        a0, r0, _ = line
        lo = hi = line[2]
        for a, r, s in self.lines:
            da = abs(a - a0)
            if da > 0.5 * math.pi:  # across 0 / pi: the same line with the normal flipped
                da, r = math.pi - da, -r
            if da <= tol and abs(r - r0) <= offset_tol:
                lo, hi = min(lo, s), max(hi, s)
        return hi - lo

    def establish(self, systematic: tuple[float, float, float] | None = None) -> None:
        """Fix the reference. Its variance: the fits' noise averages out, the heading error
        they share does not: at least the smallest heading variance among them and, given
        ``systematic`` (the variances of the rotation-scale and drift errors and their
        covariance, since the start), those errors over the fits' weighted mean turn and
        travel (a reference seen across a turn is partly fits in a frame the wheelbase error
        has turned; docs/localization.md, "Building directions, learned")."""
        self.shared = min(f[2] for f in self.fits)
        if systematic is not None:
            vk, vd, vkd = systematic
            w = self._weights()
            tw = sum(w, 0.0)
            mt = sum((wi * f[3] for wi, f in zip(w, self.fits, strict=True)), 0.0) / tw
            ms = sum((wi * f[4] for wi, f in zip(w, self.fits, strict=True)), 0.0) / tw
            self.shared = max(self.shared, vk * mt * mt + vd * ms * ms + 2.0 * vkd * mt * ms)
        self.var = 1.0 / sum((1.0 / f[1] for f in self.fits), 0.0) + self.shared
        self.established = True
        self.fits = []
        self.lines.clear()

    def prune(self, tol: float, clip: float = math.inf) -> bool:
        """Drop fits further than ``tol``, or ``clip`` of their own sd, from the mean; True if
        any were dropped."""
        b = self.beta
        keep = [f for f in self.fits if abs(f[0] - b) <= min(tol, clip * math.sqrt(f[1] + f[2]))]
        if len(keep) == len(self.fits):
            return False
        self.fits = keep or self.fits[-1:]
        self._mean()
        return True


class WallFit:
    """Wall angle on one side from every disc that sees it (``HeadingFixConfig.wall_fit``)."""

    def __init__(self, sonar_poses: Sequence[SonarPoseLike], config: HeadingFixConfig) -> None:
        self.cfg = config
        lo, hi = config.fit_bearing
        cone = config.fit_cone if config.fit_cone is not None else beam_model("cone").half_angle
        self.cone = cone
        self.min_discs = config.fit_min_discs or 3
        # per disc: index, position, heading, (cos, sin) of its two cone edges
        self.discs = {
            side: tuple(
                (
                    i,
                    p.x,
                    p.y,
                    p.heading,
                    (math.cos(p.heading + cone), math.sin(p.heading + cone)),
                    (math.cos(p.heading - cone), math.sin(p.heading - cone)),
                )
                for i, p in enumerate(sonar_poses)
                if lo <= side * p.heading <= hi
            )
            for side in (1, -1)
        }

    def fit(self, ranges: Sequence[float], side: int, phi: float) -> _Fit | None:
        """(phi, variance, foot x, foot y) of the wall on ``side`` (+1 left, -1 right),
        refined from the lateral pair's ``phi``; the foot is the point of the wall nearest
        the robot (robot frame). None when fewer than three discs agree on one line."""
        cfg = self.cfg
        lim = cfg.fit_range
        seen: list[tuple[float, _Disc]] = []
        for d in self.discs[side]:  # (a plain loop: cheaper than a comprehension here)
            r = ranges[d[0]]
            if r < lim:
                seen.append((r, d))
        if len(seen) < self.min_discs:
            return None
        got = self._fit(seen, side, phi)
        if got is not None and abs(got[0] - phi) > self.cone:
            got = self._fit(seen, side, got[0])  # echo directions depend on phi: redo
        return got

    def _fit(self, seen: list[tuple[float, _Disc]], side: int, phi: float) -> _Fit | None:
        """Weighted least squares y = a + t x through the echo points (robot frame)."""
        cfg = self.cfg
        rs0, rs1 = cfg.range_sigma
        g0, g1 = cfg.fit_gate, cfg.fit_gate_rel
        cone = self.cone
        cp, sp = math.cos(phi), -math.sin(phi)  # wall direction psi = -phi
        normal = side * 0.5 * math.pi - phi
        cn, sn = -side * sp, side * cp  # (cos, sin) of the wall normal
        pts = []
        sw = swx = swy = swxx = swxy = 0.0
        for r, (_, x, y, h, edge_p, edge_m) in seen:
            off = normal - h  # the ray closest to the normal: the normal or a cone edge
            if off > math.pi:
                off -= 2.0 * math.pi
            elif off < -math.pi:
                off += 2.0 * math.pi
            c, s = edge_p if off > cone else edge_m if off < -cone else (cn, sn)
            across = (rs0 + rs1 * r) * max(abs(s * cp - c * sp), 0.2)  # sigma across the wall
            w = 1.0 / max(across * across, 1e-12)
            px, py = x + r * c, y + r * s
            pts.append((px, py, w, g0 + g1 * r))
            sw += w
            swx += w * px
            swy += w * py
            swxx += w * px * px
            swxy += w * px * py
        while True:
            sxx = swxx - swx * swx / sw
            if sxx < 1e-9:  # no baseline along the wall (cannot happen on a real ring)
                return None
            t = (swxy - swx * swy / sw) / sxx
            a = (swy - t * swx) / sw
            worst, excess = -1, 0.0
            for k, (px, py, _, gate) in enumerate(pts):
                e = abs(py - a - t * px) - gate
                if e > excess:
                    worst, excess = k, e
            if worst < 0:
                break
            if len(pts) <= self.min_discs:
                return None
            px, py, w, _ = pts.pop(worst)
            sw -= w
            swx -= w * px
            swy -= w * py
            swxx -= w * px * px
            swxy -= w * px * py
        var = 1.0 / (sxx * (1.0 + t * t) ** 2)  # var(atan t) = var(t) / (1 + t^2)^2
        floor = cfg.fit_min_sigma if cfg.fit_min_sigma is not None else math.radians(1.0)
        f = a / (1.0 + t * t)  # the foot of the perpendicular from the robot: (-f t, f)
        return -math.atan(t), max(var, floor**2), -f * t, f


@dataclass(frozen=True, slots=True)
class _Pose:
    x: float
    y: float
    heading: float


def _turned_left(poses: Sequence[SonarPoseLike]) -> list[_Pose]:
    """The ring in a frame turned +90 deg: a wall ahead of the robot is on that frame's right,
    so ``WallFit`` on side -1 fits it; its angle is the wall's modulo 90 deg."""
    return [_Pose(p.y, -p.x, p.heading - 0.5 * math.pi) for p in poses]


class _ScaleRun:
    """One straight run of ranges to a square surface (ahead: sign -1, behind: +1): the
    range changes by ``sign`` times the true distance; ``add`` returns (S_xy, S_xx) of the
    range against the odometric distance when a long enough run ends, else None."""

    def __init__(self, cfg: HeadingFixConfig, sign: float, gain: float = 1.0) -> None:
        self.cfg, self.sign, self.gain = cfg, sign, gain
        self.pts: list[tuple[float, float]] = []  # (odometric distance, range)
        self.s = self.th = 0.0
        self.skips = 0

    def add(self, ds: float, dth: float, r: float, ok: bool) -> tuple[float, float] | None:
        cfg = self.cfg
        ok = ok and ds >= 0.0
        if self.pts:
            self.s += ds
            self.th += dth
            if abs(self.th) > cfg.scale_turn:
                return self._close()
            if ok:
                s0, r0 = self.pts[-1]
                if abs(r - (r0 + self.sign * (self.s - s0))) < cfg.scale_jump:
                    self.pts.append((self.s, r))
                    self.skips = 0
                    return None
            self.skips += 1
            return self._close() if self.skips > cfg.scale_skip else None
        if ok:
            self.s = self.th = 0.0
            self.skips = 0
            self.pts = [(0.0, r)]
        return None

    def _close(self) -> tuple[float, float] | None:
        run, self.pts = self.pts, []
        if len(run) < 8 or run[-1][0] - run[0][0] < self.cfg.scale_min_run:
            return None
        n = len(run)
        ms = sum((p[0] for p in run), 0.0) / n
        mr = sum((p[1] for p in run), 0.0) / n
        sxx = sum(((p[0] - ms) ** 2 for p in run), 0.0)
        sxy = sum(((p[0] - ms) * (p[1] - mr) for p in run), 0.0)
        return sxy, sxx


def side_discs(sonar_poses: Sequence[SonarPoseLike]) -> list[tuple[int, int, float, float]]:
    """The +-90 deg discs (within 5 deg), as (index, side: +1 left / -1 right, x, y)."""
    return [
        (i, 1 if p.heading > 0 else -1, p.x, p.y)
        for i, p in enumerate(sonar_poses)
        if abs(abs(p.heading) - 0.5 * math.pi) < math.radians(5.0)
    ]


class SideRun:
    """One side disc's range against the odometric travel of a straight run (``side_*``
    settings); ``add`` returns (phi, variance) each time side_window m of one wall are in.

    A wall at phi to the motion (left side: side = +1) is at r = d - side (x_d sin phi +
    y_d cos phi) from the disc at (x_d, y_d), while the centre's distance d falls by side sin
    phi per metre. Turning by D from the run's start heading (phi = phi0 + D) adds side (A +
    x_d D) to the range (A: the integral of D over the travel, to first order), which is
    taken out, so the slope of the corrected range against travel is -side sin phi0."""

    __slots__ = ("active", "area", "cfg", "last", "n", "s", "s0", "side", "sums", "th", "x")

    def __init__(self, cfg: HeadingFixConfig, side: int, x: float) -> None:
        self.cfg, self.side, self.x = cfg, side, x
        self.active = False  # a run is on (it spans windows)
        self.s = self.th = self.area = 0.0  # since the run's start: travel, turn, its integral
        self.last = 0.0  # the run's last corrected range
        self.n = 0  # readings in the current window, from travel s0
        self.s0 = 0.0
        self.sums = [0.0, 0.0, 0.0, 0.0, 0.0]  # of s, r, s^2, s r, r^2 (corrected ranges)

    def _start(self) -> None:
        self.active = True
        self.s = self.th = self.area = 0.0
        self.n = 0

    def add(self, ds: float, dth: float, r: float | None) -> tuple[float, float] | None:
        cfg = self.cfg
        if self.active:
            if ds < 0.0 or abs(self.th + dth) > cfg.side_turn:
                self.active = False  # reversing or turning: the run ends
            else:
                self.area += (self.th + 0.5 * dth) * ds
                self.s += ds
                self.th += dth
        if r is None or r >= cfg.fit_range:
            return None  # stale, no echo or too far
        if not self.active:
            self._start()
        rc = r + self.side * (self.area + self.x * self.th)
        n, (ss, sr, sss, ssr, srr) = self.n, self.sums
        pred = self.last
        if n >= 2:  # along the window's line
            den = n * sss - ss * ss
            t = (n * ssr - ss * sr) / den if den > 1e-12 else 0.0
            pred = (sr - t * ss) / n + t * self.s
        if self.s > 0.0 and abs(rc - pred) > cfg.side_jump[0] + cfg.side_jump[1] * r:
            self._start()  # a door, a corner, a box: another surface, a new run from here
            rc, n = r, 0
        self.last = rc
        if n == 0:
            self.s0 = self.s
            self.sums = [0.0, 0.0, 0.0, 0.0, 0.0]
        s = self.s
        sums = self.sums
        sums[0] += s
        sums[1] += rc
        sums[2] += s * s
        sums[3] += s * rc
        sums[4] += rc * rc
        self.n = n = n + 1
        if n < 8 or s - self.s0 < cfg.side_window:
            return None
        ss, sr, sss, ssr, srr = sums
        sxx = sss - ss * ss / n
        sxy = ssr - ss * sr / n
        syy = srr - sr * sr / n
        t = sxy / sxx
        res = max(syy - t * sxy, 0.0)
        self.n = 0  # the next window shares no reading with this one (the run goes on)
        sigma = cfg.range_sigma[0] + cfg.range_sigma[1] * sr / n  # sonar noise at the wall
        sig2 = max(res / (n - 2), sigma * sigma)
        if sig2 > (2.0 * sigma) ** 2 + 1e-4 or abs(t) >= 0.5:
            return None  # not one straight surface
        phi = -self.side * math.asin(t) + self.th  # at the run's end
        return phi, sig2 / sxx / (1.0 - t * t) + cfg.side_min_sigma**2


class HeadingCorrector:
    def __init__(
        self,
        config: HeadingFixConfig | None = None,
        sonar_poses: Sequence[SonarPoseLike] | None = None,
        sonar_model: str = "cone",
        pair_offsets: tuple[float, float] = (math.radians(10.0), math.radians(10.0)),
    ) -> None:
        cfg = config or HeadingFixConfig()
        if cfg.fit_cone is None:
            cfg = replace(cfg, fit_cone=beam_model(sonar_model).half_angle)
        defaults = _MODEL_FIT.get(sonar_model, _MODEL_FIT["polaroid"])
        cfg = replace(cfg, **{k: v for k, v in defaults.items() if getattr(cfg, k) is None})
        self.cfg = cfg
        assert cfg.dir_tol is not None  # every _MODEL_FIT entry sets it (and the shares)
        assert cfg.dir_share is not None and cfg.fix_share is not None
        self._dir_tol: float = cfg.dir_tol
        self._dir_share: float = cfg.dir_share
        self._fix_share: float = cfg.fix_share
        self._pair_offsets = pair_offsets
        self.wall_fit: WallFit | None = None
        self.front_fit: WallFit | None = None  # a wall ahead (front_fit setting)
        self._side_discs = side_discs(sonar_poses or ())  # for the side runs
        if self.cfg.wall_fit and sonar_poses is not None:
            self.wall_fit = WallFit(sonar_poses, self.cfg)
            if self.cfg.front_fit:
                self.front_fit = WallFit(_turned_left(sonar_poses), self.cfg)
        self.reset()

    @property
    def _drift_sigma(self) -> float:
        """Prior sd of the heading drift (calibrated or not)."""
        cfg = self.cfg
        return cfg.drift_sigma if cfg.drift_rate is None else cfg.drift_sigma_calibrated

    @property
    def _scale_sigma(self) -> float:
        """Prior sd of the wheel-scale error (calibrated or not)."""
        cfg = self.cfg
        return cfg.scale_sigma if cfg.distance_factor is None else cfg.scale_sigma_calibrated

    @property
    def _scale_var(self) -> float:
        """Variance of the wheel-scale estimate: the prior shrunk by the scale runs' evidence
        (pseudo-data ``scale_prior``), never below ``scale_floor``."""
        p = self.cfg.scale_prior
        vs = self._scale_sigma**2 * (p / (self._den + p) if self.cfg.scale_fix else 1.0)
        return max(vs, self.cfg.scale_floor**2)

    @property
    def _rot_sigma(self) -> float:
        """Prior sd of the rotation-scale error (calibrated or not)."""
        cfg = self.cfg
        return cfg.rot_sigma if cfg.rotation_factor is None else cfg.rot_sigma_calibrated

    def reset(self) -> None:
        self.prev: Pose | None = None
        self.pose: Pose = (0.0, 0.0, 0.0)
        self.dirs: list[_Direction] = []  # learned building directions (observe_wall)
        self.travel = 0.0  # m, odometric path length
        self.odom_th = 0.0  # rad, odometry's (calibrated) heading change since the start, unwrapped
        self.start_th = 0.0
        self._turned = 0.0  # rad, sum of |dth|
        self.rejected = 0  # fixes the guard refused
        self.raw: Pose = (0.0, 0.0, 0.0)  # heading-corrected, unscaled
        self.start = (0.0, 0.0)
        self.last_fwd = self.last_dth = 0.0
        self.scale = 1.0
        self.drift = 0.0  # estimated heading drift, rad per metre (removed from each step)
        # heading filter (h: heading error, d: drift per metre, k: rotation scale error)
        self._P = [
            [1e-6, 0.0, 0.0],
            [0.0, self._drift_sigma**2, 0.0],
            [0.0, 0.0, self._rot_sigma**2],
        ]
        self.rot = 0.0  # estimated rotation scale error (removed from each turn)
        self._held: _Direction | None = None  # the reference the last fix was against
        # building evidence: every fit's direction and travel (dir_share), and the running
        # share of fits along a reference from the first reference on (fix_share)
        self._recent: deque[tuple[float, float]] = deque(maxlen=_MAX_RECENT)
        self.share = 1.0
        self.references = 0  # established directions (in self.dirs)
        self._num = self._den = 0.0  # pooled sum(slope * Sxx), sum(Sxx)
        self._turn = False  # which side WallFit tries first (observe_walls)
        self._side_runs = [SideRun(self.cfg, d[1], d[2]) for d in self._side_discs]
        self._side_last = [math.nan] * len(self._side_discs)  # a repeated value is stale
        # the scale pairs' discs (``pair_offsets``: rad off straight ahead / behind) range a
        # square surface along the lobe ray nearest its normal: r = d / cos(max(0, off -
        # half-angle)), so r changes by that factor times the true distance (ray: 1.5 %)
        cone = self.cfg.fit_cone or 0.0
        gain = [math.cos(max(0.0, off - cone)) for off in self._pair_offsets]
        self._front = _ScaleRun(self.cfg, -1.0, gain[0])
        self._rear = _ScaleRun(self.cfg, 1.0, gain[1])
        # covariance of the random part of (x, y, theta) (row-major 3x3, theta var = hh)
        self._cov = [[1e-8, 0.0, 0.0], [0.0, 1e-8, 0.0], [0.0, 0.0, self._P[0][0]]]

    @property
    def covariance(self) -> tuple[tuple[float, float, float], ...]:
        """3x3 covariance of the pose estimate (x, y, theta): the random part carried by
        ``update``/``observe_wall`` plus two systematic parts of the displacement d from the
        start: the wheel scale along d (one factor for the whole path) and, across d, the
        error of the reference the heading is held to (no fix against it measures it: it
        turns the path about the start; docs/localization.md, "Covariance")."""
        c = self._cov
        x0, y0 = self.start
        dx, dy = self.pose[0] - x0, self.pose[1] - y0
        vs = self._scale_var
        # the held reference's whole error (inherited + its fits'): the path turned about the start
        vr = 0.0 if self._held is None else self._held.var
        return (
            (c[0][0] + vs * dx * dx + vr * dy * dy, c[0][1] + (vs - vr) * dx * dy, c[0][2]),
            (c[1][0] + (vs - vr) * dx * dy, c[1][1] + vs * dy * dy + vr * dx * dx, c[1][2]),
            (c[2][0], c[2][1], c[2][2]),
        )

    def learned(self) -> OdometryCalibration:
        """The robot's systematic odometry errors as learned so far: the configured factors
        with the filter's residual states folded in, each with its sd (the filter's posterior,
        never below the calibrated priors' floors). A later run configured with them starts
        calibrated (docs/localization.md, "Learned odometry")."""
        cfg = self.cfg
        rf = cfg.rotation_factor or 1.0
        rf_new = rf / (1.0 - self.rot)  # the filter removed rot of every calibrated turn
        dr = (cfg.drift_rate or 0.0) + self.drift * rf_new
        df = (cfg.distance_factor or 1.0) / self.scale
        P = self._P
        return OdometryCalibration(
            rotation_factor=rf_new,
            drift_rate=dr,
            distance_factor=df,
            rot_sigma=max(math.sqrt(P[2][2]), _CAL_FLOOR[0]),
            drift_sigma=max(math.sqrt(P[1][1]), _CAL_FLOOR[1]),
            scale_sigma=math.sqrt(self._scale_var),
        )

    @property
    def state(self) -> HeadingFixState:
        """The corrections' footing now (docs/localization.md, "Clutter")."""
        refs = self.references
        paused = self.cfg.enabled and refs > 0 and self._paused
        return HeadingFixState(refs, self.share, paused, self.rejected)

    @property
    def _paused(self) -> bool:
        """Fixes wait: too few of the recent wall fits lie along a reference (fix_share)."""
        return self.cfg.building_evidence and self.share < self._fix_share

    def observe_front(self, a: float, b: float) -> None:
        """Ranges of the +-10 deg discs after the last update() (see HeadingFixConfig)."""
        self._observe_pair(self._front, a, b)

    def observe_rear(self, a: float, b: float) -> None:
        """Ranges of the +-170 deg discs: a square surface behind recedes by the true
        distance travelled, which measures the scale as a surface ahead does."""
        self._observe_pair(self._rear, a, b)

    def _observe_pair(self, run: _ScaleRun, a: float, b: float) -> None:
        cfg = self.cfg
        if not cfg.scale_fix:
            return
        lo, hi = cfg.scale_range
        r = 0.5 * (a + b)
        ok = abs(a - b) < cfg.scale_agree[0] + cfg.scale_agree[1] * r and lo < a < hi
        done = run.add(self.last_fwd, self.last_dth, r, ok and lo < b < hi)
        if done is not None:
            sxy, sxx = done
            # the guard for the scale: a run whose slope is implausible for the wheel-scale
            # prior (scale_sigma) and its own range noise is another surface, not evidence
            slope = run.sign * run.gain * sxy / sxx
            var = self._scale_sigma**2 + (cfg.range_sigma[0] + cfg.range_sigma[1] * r) ** 2 / sxx
            if (slope - self.scale) ** 2 > cfg.innovation_gate**2 * var:
                self.rejected += 1
                return
            self._num += slope * sxx  # slope (-dr/ds ahead, +dr/ds behind) x Sxx
            self._den += sxx
            p = cfg.scale_prior
            lo, hi = cfg.scale_bounds
            self.scale = min(max((self._num + p) / (self._den + p), lo), hi)
            self._scaled()

    def update(self, odom: Pose) -> Pose:
        """Re-integrate the odometry increment with the corrected heading. An increment
        longer than ``max_step`` is no motion but a new odometry frame: start over there."""
        self.last_fwd = self.last_dth = 0.0
        if (
            self.prev is not None
            and math.hypot(odom[0] - self.prev[0], odom[1] - self.prev[1]) > self.cfg.max_step
        ):
            self.reset()
        if self.prev is None:
            self.prev = odom
            self.pose = self.raw = odom
            self.start = (odom[0], odom[1])
            self.start_th = odom[2]
            return odom
        px, py, pth = self.prev
        dx, dy = odom[0] - px, odom[1] - py
        c, s = math.cos(pth), math.sin(pth)
        fwd, lat = c * dx + s * dy, -s * dx + c * dy  # increment in the odometry robot frame
        dth = _wrap(odom[2] - pth)
        if self.cfg.distance_factor is not None:
            fwd, lat = fwd / self.cfg.distance_factor, lat / self.cfg.distance_factor
        if self.cfg.drift_rate is not None:
            dth -= self.cfg.drift_rate * fwd
        if self.cfg.rotation_factor is not None:
            dth /= self.cfg.rotation_factor  # the calibrated turn
        self.last_fwd, self.last_dth = fwd, dth
        self.travel += math.hypot(fwd, lat)
        self.odom_th += dth
        self._turned += abs(dth)
        x, y, th = self.raw
        # rotate the increment by the heading correction (corrected - odometric)
        corr = _wrap(th - pth)
        cc, sc = math.cos(pth + corr), math.sin(pth + corr)
        self._predict(dth, fwd)
        if self.cfg.drift_cal:
            dth -= self.drift * fwd + self.rot * dth
        self._propagate(cc * fwd - sc * lat, sc * fwd + cc * lat, abs(fwd) + abs(lat))
        self.raw = (x + cc * fwd - sc * lat, y + sc * fwd + cc * lat, _wrap(th + dth))
        self.prev = odom
        return self._scaled()

    @property
    def _hvar(self) -> float:
        """Variance of the heading against the start frame: the filter's (the heading against
        the references) or, if larger, the variance the reference last used inherited."""
        held = self._held
        floor = held.shared if held is not None and self.cfg.drift_cal else 0.0
        return max(self._P[0][0], floor)

    def _propagate(self, gx: float, gy: float, ds: float) -> None:
        """EKF prediction of the random covariance for a step (gx, gy) in the world frame:
        F = d(pose')/d(pose) carries the heading variance into position; Q adds the odometry
        walk. The heading variance itself is the heading filter's (``_P[0][0]``)."""
        c = self._cov
        # F = [[1, 0, -gy], [0, 1, gx], [0, 0, 1]]
        c02, c12, c22 = c[0][2], c[1][2], c[2][2]
        xx = c[0][0] - 2.0 * gy * c02 + gy * gy * c22
        xy = c[0][1] - gy * c12 + gx * c02 - gx * gy * c22
        yy = c[1][1] + 2.0 * gx * c12 + gx * gx * c22
        x2 = c02 - gy * c22
        y2 = c12 + gx * c22
        q = self.cfg.walk_var * ds
        h = self._hvar
        self._cov = [[xx + q, xy, x2], [xy, yy + q, y2], [x2, y2, h]]

    def _heading_fixed(self, r: float) -> None:
        """Kalman update of the covariance for a heading measurement of variance r."""
        c = self._cov
        s = c[2][2] + r
        r0, r1, r2 = c
        c0, c1, c2 = r0[2], r1[2], r2[2]  # c - col col^T / s, unrolled (per-step path)
        self._cov = [
            [r0[0] - c0 * c0 / s, r0[1] - c0 * c1 / s, r0[2] - c0 * c2 / s],
            [r1[0] - c1 * c0 / s, r1[1] - c1 * c1 / s, r1[2] - c1 * c2 / s],
            [r2[0] - c2 * c0 / s, r2[1] - c2 * c1 / s, self._hvar],
        ]

    def _scaled(self) -> Pose:
        """The heading-corrected path rescaled about the start (constant wheel-scale error)."""
        k = self.scale
        x0, y0 = self.start
        x, y, th = self.raw
        self.pose = (x0 + k * (x - x0), y0 + k * (y - y0), th)
        return self.pose

    def observe_walls(
        self, ranges: Sequence[float], walls: Sequence[tuple[int, float]], turn_rate: float = 0.0
    ) -> None:
        """Walls perception tracks, as (side, phi) with side +1 left / -1 right: one fix, from
        the first side ``WallFit`` refines (the sides take turns going first: a fit carries
        ~30x a lateral pair's information), else from the lateral pairs' mean. ``turn_rate``
        (rad/s): no fix while turning faster than ``fit_turn``."""
        cfg = self.cfg
        if cfg.side_fit:
            self._observe_sides(ranges)
        if abs(turn_rate) > cfg.fit_turn:
            return
        walls = [w for w in walls if abs(w[1]) <= cfg.fit_phi_max]
        fit = self.wall_fit
        if fit is not None:
            self._turn = not self._turn
            for side, phi in walls[::-1] if self._turn else walls:
                got = fit.fit(ranges, side, phi)
                if got is not None:
                    var = got[1] * (1.0 + (got[0] / cfg.fit_phi) ** 6)
                    self.observe_wall(got[0], var, (got[2], got[3]))
                    return
            front = self.front_fit
            if front is not None and (got := front.fit(ranges, -1, 0.0)) is not None:
                if abs(got[0]) <= cfg.fit_phi_max:
                    self.observe_wall(got[0], got[1] * (1.0 + (got[0] / cfg.fit_phi) ** 6))
                return
        if walls:
            self.observe_wall(sum((p for _, p in walls), 0.0) / len(walls))

    def _observe_sides(self, ranges: Sequence[float]) -> None:
        """The side runs (``side_fit``): a fix from each run that completes a window."""
        for k, (i, side, x, y) in enumerate(self._side_discs):
            r = float(ranges[i])
            fresh = r != self._side_last[k]  # a repeated value is no new reading
            self._side_last[k] = r
            got = self._side_runs[k].add(self.last_fwd, self.last_dth, r if fresh else None)
            if got is not None:
                self.observe_wall(got[0], got[1], (x, y + side * r))

    def observe_wall(
        self, phi: float, var: float | None = None, foot: tuple[float, float] | None = None
    ) -> None:
        """A straight wall at heading phi relative to the robot (phi > 0: robot turned left of
        the wall direction). A wall along an established building direction pulls the heading
        towards it; otherwise the fit is evidence for a candidate direction.
        ``var``: the measurement's variance (rad^2; default wall_sigma^2). ``foot``: the
        wall's point nearest the robot (robot frame), which places the wall as a line. A wall
        near a reference but beyond ``new_dir_k`` sigma of it is a candidate's, not a fix."""
        cfg = self.cfg
        if not cfg.enabled:
            return
        r = cfg.wall_sigma**2 if var is None else var
        x, y, th = self.raw
        psi = th - phi  # wall direction in the estimate frame
        grid = cfg.grid
        ref, err = None, cfg.snap_tol
        for d in self.dirs:
            if d.established and abs(e := _wrap_grid(psi - d.beta, grid)) <= err:
                ref, err = d, abs(e)
        z = 0.0 if ref is None else _wrap_grid(psi - ref.beta, grid)  # estimate - reference
        # the reference's own noise: the heading error it inherited (shared) is common to every
        # fix against it, so it is no fix's noise; it bounds the heading's variance instead
        own = 0.0 if ref is None else ref.var - ref.shared
        if ref is not None and z * z > cfg.new_dir_k**2 * (self._P[0][0] + r + own):
            ref = None  # another direction near this one, not a fix
        if cfg.building_evidence:
            self._recent.append((psi, self.travel))
            if self.references:
                self.share += ((ref is not None) - self.share) / cfg.share_fits
        if ref is None:
            line = None
            if foot is not None:  # the wall as a line in the estimate frame
                c, s = math.cos(th), math.sin(th)
                fx, fy = x + c * foot[0] - s * foot[1], y + s * foot[0] + c * foot[1]
                a = psi % math.pi
                line = (a, math.cos(a) * fy - math.sin(a) * fx, self.travel)
            self._candidate(psi, th, r, line)
            return
        if not self._plausible(th - z):
            self.rejected += 1
            return
        if self._paused:
            return  # walls every way: an obstacle's face, not the building's
        self._held = ref
        if cfg.drift_cal:
            e = -self._update(z, r + own)
            if e:
                self._heading_fixed(r + own)
        else:
            e = -cfg.gain * z
        self.raw = (x, y, _wrap(th + e))
        self._scaled()

    def odometry_heading_var(self) -> float:
        """Variance of raw odometry's own heading error (no fixes): the random walk, the
        wheelbase (rotation scale) error on the net rotation, the drift per metre."""
        cfg = self.cfg
        return (
            cfg.heading_q * self.travel
            + cfg.turn_q * self._turned
            + (self._rot_sigma * self.odom_th) ** 2
            + (self._drift_sigma * self.travel) ** 2
            + 1e-6
        )

    def _plausible(self, th: float) -> bool:
        """The guard: a corrected heading ``th`` within guard_k sd of raw odometry's."""
        odo = self.start_th + self.odom_th
        k = self.cfg.guard_k
        return _wrap(th - odo) ** 2 <= k * k * self.odometry_heading_var()

    def _candidate(self, psi: float, th: float, r: float, line: _Line | None = None) -> None:
        """Evidence for a building direction that is not yet a reference (dir_* settings)."""
        cfg = self.cfg
        s, grid, hh = self.travel, cfg.grid, self._hvar
        self.dirs = [d for d in self.dirs if d.established or s - d.s0 <= cfg.dir_expire]
        tol = self._dir_tol
        near = [d for d in self.dirs if abs(_wrap_grid(psi - d.beta, grid)) <= tol]
        if any(d.established for d in near):
            return  # a reference's own wall, too far off to be a fix: nothing to learn
        if not near:
            self.dirs.append(_Direction((psi, r, hh, self.odom_th, s), th, line))
            return
        d = near[0]
        d.add((psi, r, hh, self.odom_th, s), th, grid, line)
        if len(d.fits) < cfg.dir_fits or (d.s1 - d.s0 < cfg.dir_travel and d.turn < cfg.dir_turn):
            return
        if d.prune(tol, cfg.dir_clip):
            return  # not yet consistent: outliers dropped, the rest wait for more
        if sum((1.0 / f[1] for f in d.fits), 0.0) < cfg.dir_info**-2:
            return  # not yet precise enough
        lt = cfg.dir_line_tol  # (only fits placed as lines count: WallFit's, not the pairs')
        if (lt is not None and d.lines) and (
            line is None or d.line_support(line, tol, lt) < cfg.dir_travel
        ):
            return  # no one straight wall seen over dir_travel yet (a corner's chord)
        if cfg.building_evidence and not self._dominant(d):
            return  # the fits scatter: an obstacle field, not a building's direction
        if self.references < cfg.dir_max:
            P = self._P  # the first reference's fits' heading errors: all since the start
            d.establish((P[2][2], P[1][1], P[1][2]) if self.references == 0 else None)
            self.references += 1

    def _dominant(self, d: _Direction) -> bool:
        """Building evidence for ``d``: it holds dir_share of the fits of the last dir_expire
        m (each within dir_tol of its direction, modulo the grid)."""
        cfg = self.cfg
        s, grid, tol = self.travel, cfg.grid, self._dir_tol
        recent = [p for p, q in self._recent if s - q <= cfg.dir_expire]
        near = sum(abs(_wrap_grid(p - d.beta, grid)) <= tol for p in recent)
        return not recent or near >= self._dir_share * len(recent)

    def _predict(self, dth: float, ds: float) -> None:
        """The heading error h grows by d * ds + k * dth (the residual drift and rotation
        scale errors) and a random walk: P = F P F^T + Q, F = [[1, ds, dth], [0, 1, 0],
        [0, 0, 1]]."""
        cfg = self.cfg
        P = self._P
        r0 = [P[0][0] + ds * P[1][0] + dth * P[2][0], P[0][1] + ds * P[1][1] + dth * P[2][1]]
        r0.append(P[0][2] + ds * P[1][2] + dth * P[2][2])
        hh = r0[0] + ds * r0[1] + dth * r0[2] + cfg.turn_q * abs(dth) + cfg.heading_q * abs(ds)
        P[0][0] = hh
        P[0][1] = P[1][0] = r0[1]
        P[0][2] = P[2][0] = r0[2]

    def _update(self, z: float, r: float) -> float:
        """Wall fix z = heading error (estimate - reference direction): returns the heading
        error to remove; the drift and rotation-scale estimates take their share (Kalman
        gain of the 3-state filter). The filter's variance is the heading against the
        references: it may fall below what the reference inherited (``_hvar`` keeps that). (No
        gate here: observe_wall sends a wall beyond new_dir_k sigma to the candidates.)"""
        P = self._P
        sv = P[0][0] + r
        p0, p1, p2 = P
        c0, c1, c2 = p0[0], p1[0], p2[0]
        k0, k1, k2 = c0 / sv, c1 / sv, c2 / sv  # the gain
        self._P = [  # P - k col^T, unrolled (per-step path)
            [p0[0] - k0 * c0, p0[1] - k0 * c1, p0[2] - k0 * c2],
            [p1[0] - k1 * c0, p1[1] - k1 * c1, p1[2] - k1 * c2],
            [p2[0] - k2 * c0, p2[1] - k2 * c1, p2[2] - k2 * c2],
        ]
        cfg = self.cfg
        lim = cfg.drift_bounds
        self.drift = min(max(self.drift + k1 * z, -lim), lim)
        lim = cfg.rot_bounds
        self.rot = min(max(self.rot + k2 * z, -lim), lim)
        return k0 * z
