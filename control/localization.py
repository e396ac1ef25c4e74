"""Dead-reckoning heading correction from walls (PROPOSAL, not in the paper).

The paper compensates odometric error with a tolerance circle around the goal (Sec. V,
Fig. 10). Here the odometry increments are re-integrated with a heading that is pulled towards
the nearest multiple of 90 deg (relative to the start heading) of the sonar-measured wall
direction, whenever a straight wall is tracked: indoor walls are mostly rectilinear
("Manhattan world"). Walls more than ``snap_tol`` off any such direction are ignored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Pose = tuple[float, float, float]


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


@dataclass(frozen=True, slots=True)
class HeadingFixConfig:
    enabled: bool = True
    snap_tol: float = math.radians(12.0)  # wall direction must be this close to a grid axis
    gain: float = 0.05  # complementary-filter gain per wall measurement (drift_cal off)
    # heading drift calibration (PROPOSAL, README): a 2-state Kalman filter on (heading
    # error, heading drift per metre) fed by the wall fixes; the drift estimate is removed from
    # every odometry step, so the heading stays right between walls. Off: the filter above.
    drift_cal: bool = True
    wall_sigma: float = math.radians(6.0)  # rad, wall-direction noise (measured: ~5-6 deg)
    heading_q: float = 9.2e-4  # rad^2 per m travelled: straight-line gain ~0.05 (as `gain`)
    turn_q: float = 2.5e-5  # rad^2 per rad turned (random walk)
    drift_sigma: float = math.radians(0.5)  # rad/m, prior std of the heading drift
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


class HeadingCorrector:
    def __init__(self, config: HeadingFixConfig | None = None) -> None:
        self.cfg = config or HeadingFixConfig()
        self.reset()

    def reset(self) -> None:
        self.prev: Pose | None = None
        self.pose: Pose = (0.0, 0.0, 0.0)
        self.axis0 = 0.0
        self.raw: Pose = (0.0, 0.0, 0.0)  # heading-corrected, unscaled
        self.start = (0.0, 0.0)
        self.last_fwd = self.last_dth = 0.0
        self.scale = 1.0
        self.drift = 0.0  # estimated heading drift, rad per metre (removed from each step)
        self._p = (1e-6, 0.0, self.cfg.drift_sigma**2)  # covariance (hh, hd, dd)
        self._num = self._den = 0.0  # pooled sum(slope * Sxx), sum(Sxx)
        self._run: list[tuple[float, float]] = []  # (odometric distance, range)
        self._run_s = self._run_th = 0.0
        self._skips = 0

    def observe_front(self, a: float, b: float) -> None:
        """Ranges of the +-10 deg discs after the last update() (see HeadingFixConfig)."""
        cfg = self.cfg
        if not cfg.scale_fix:
            return
        ds, dth = self.last_fwd, self.last_dth
        lo, hi = cfg.scale_range
        r = 0.5 * (a + b)
        ok = abs(a - b) < cfg.scale_agree[0] + cfg.scale_agree[1] * r and lo < a < hi
        ok = ok and lo < b < hi and ds >= 0.0
        if self._run:
            self._run_s += ds
            self._run_th += dth
            if abs(self._run_th) > cfg.scale_turn:
                self._close_run()
            elif ok:
                s0, r0 = self._run[-1]
                if abs(r - (r0 - (self._run_s - s0))) < cfg.scale_jump:
                    self._run.append((self._run_s, r))
                    self._skips = 0
                    return
                ok = False
            if self._run:
                self._skips += 1
                if self._skips > cfg.scale_skip:
                    self._close_run()
                return
        if ok:
            self._run_s = self._run_th = 0.0
            self._skips = 0
            self._run = [(0.0, r)]

    def _close_run(self) -> None:
        run, self._run = self._run, []
        if len(run) < 8 or run[-1][0] - run[0][0] < self.cfg.scale_min_run:
            return
        n = len(run)
        ms = sum(p[0] for p in run) / n
        mr = sum(p[1] for p in run) / n
        sxx = sum((p[0] - ms) ** 2 for p in run)
        sxy = sum((p[0] - ms) * (p[1] - mr) for p in run)
        self._num += -sxy  # slope -dr/ds times Sxx
        self._den += sxx
        p = self.cfg.scale_prior
        lo, hi = self.cfg.scale_bounds
        self.scale = min(max((self._num + p) / (self._den + p), lo), hi)
        self._scaled()

    def update(self, odom: Pose) -> Pose:
        """Re-integrate the odometry increment with the corrected heading."""
        self.last_fwd = self.last_dth = 0.0
        if self.prev is None:
            self.prev = odom
            self.pose = self.raw = odom
            self.start = (odom[0], odom[1])
            self.axis0 = odom[2]
            return odom
        px, py, pth = self.prev
        dx, dy = odom[0] - px, odom[1] - py
        c, s = math.cos(pth), math.sin(pth)
        fwd, lat = c * dx + s * dy, -s * dx + c * dy  # increment in the odometry robot frame
        dth = _wrap(odom[2] - pth)
        self.last_fwd, self.last_dth = fwd, dth
        x, y, th = self.raw
        # rotate the increment by the heading correction (corrected - odometric)
        corr = _wrap(th - pth)
        cc, sc = math.cos(pth + corr), math.sin(pth + corr)
        if self.cfg.drift_cal:
            self._predict(dth, fwd)
            dth -= self.drift * fwd
        self.raw = (x + cc * fwd - sc * lat, y + sc * fwd + cc * lat, _wrap(th + dth))
        self.prev = odom
        return self._scaled()

    def _scaled(self) -> Pose:
        """The heading-corrected path rescaled about the start (constant wheel-scale error)."""
        k = self.scale
        x0, y0 = self.start
        x, y, th = self.raw
        self.pose = (x0 + k * (x - x0), y0 + k * (y - y0), th)
        return self.pose

    def observe_wall(self, phi: float) -> None:
        """A straight wall at heading phi relative to the robot (phi > 0: robot turned left of
        the wall direction): pull the heading towards the grid direction nearest the wall."""
        cfg = self.cfg
        if not cfg.enabled:
            return
        x, y, th = self.raw
        psi = th - phi - self.axis0  # wall direction in the start frame
        snapped = round(psi / cfg.grid) * cfg.grid
        e = _wrap(snapped - psi)
        if abs(e) > cfg.snap_tol:
            return
        if cfg.drift_cal:
            e = -self._update(-e)
        else:
            e *= cfg.gain
        self.raw = (x, y, _wrap(th + e))
        self._scaled()

    def _predict(self, dth: float, ds: float) -> None:
        """The heading error h grows by d * ds (d: residual drift) and a random walk."""
        hh, hd, dd = self._p
        cfg = self.cfg
        hh += 2.0 * ds * hd + ds * ds * dd + cfg.turn_q * abs(dth) + cfg.heading_q * abs(ds)
        self._p = (hh, hd + ds * dd, dd)

    def _update(self, z: float) -> float:
        """Wall fix z = heading error (estimate - wall grid): returns the heading error to
        remove; the drift estimate takes its share (Kalman gain of the 2-state filter)."""
        hh, hd, dd = self._p
        sv = hh + self.cfg.wall_sigma**2
        kh, kd = hh / sv, hd / sv
        self._p = ((1.0 - kh) * hh, (1.0 - kh) * hd, dd - kd * hd)
        lim = self.cfg.drift_bounds
        self.drift = min(max(self.drift + kd * z, -lim), lim)
        return kh * z
