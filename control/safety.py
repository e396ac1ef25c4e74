"""Safety governor on the fused command (PROPOSAL, not in the paper; applied after the DIFs).

Bounds the speed u so that the robot can always stop before the first echo point it would
touch while following the commanded arc (curvature w/u): with decel a and one control period
of latency tau, the stop distance u tau + u^2 / 2a must not exceed the free arc length s,
i.e. u <= a (sqrt(tau^2 + 2 s / a) - tau). w is left alone: the robot is a disc, so turning in
place never makes contact. Echo points of the last ``keep`` s are remembered in the odometry
frame, so a box corner that leaves the front discs and falls into the sonar gaps between the
50 and 90 deg discs (or a surface lost to specular reflection) still bounds the speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .perception import Perception

Pose = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class GovernorConfig:
    enabled: bool = True
    radius: float = 0.26  # m, robot disc (0.25 + 5 mm contact skin) + 5 mm
    stop_margin: float = 0.04  # m, free arc length kept when stopped
    decel: float = 0.3  # m/s^2, trans_decel (protocol geometry, MobileSim default)
    latency: float = 0.1  # s, one control period before the command takes effect
    keep: float = 1.5  # s, echo-point memory
    reach: float = 1.2  # m, only echoes within this range are stored / checked


class SafetyGovernor:
    def __init__(self, perception: Perception, config: GovernorConfig | None = None) -> None:
        self.cfg = config or GovernorConfig()
        ring = perception.ring
        self._sx = np.array(ring.x)
        self._sy = np.array(ring.y)
        self._sc = np.array(ring.c)
        self._ss = np.array(ring.s)
        self._n = len(ring.idx)
        self._k = 0
        self._slots = 0
        self.free = math.inf
        # gap pairs: the front 50 deg and 90 deg discs on each side (no disc sees 57-83 deg)
        deg = [math.degrees(h) for h in ring.h]
        front = [k for k in range(self._n) if ring.x[k] > 0.0]
        self._pairs = [
            (a, b)
            for sgn in (1.0, -1.0)
            for a in front
            for b in front
            if abs(deg[a] - 50.0 * sgn) < 5.0 and abs(deg[b] - 90.0 * sgn) < 5.0
        ]
        self._m = self._n + 2 * len(self._pairs)
        self._buf = np.zeros((1, self._m, 2))
        self._ok = np.zeros((1, self._m), dtype=bool)
        self._dt = 0.0
        self.reset()

    def reset(self) -> None:
        self._buf[:] = 0.0
        self._ok[:] = False
        self._k = 0
        self.free = math.inf
        self.v = 0.0  # m/s, speed measured from the odometry
        self._prev: Pose | None = None

    def _resize(self, dt: float) -> None:
        slots = max(1, round(self.cfg.keep / dt))
        self._dt = dt
        if slots != self._slots:
            self._slots = slots
            self._buf = np.zeros((slots, self._m, 2))
            self._ok = np.zeros((slots, self._m), dtype=bool)
            self._k = 0

    def observe(self, r: list[float], pose: Pose, dt: float) -> None:
        """Store this sweep's echo points (used sonars, clipped ranges) in the odometry frame."""
        if dt != self._dt:
            self._resize(dt)
        x, y, th = pose
        if self._prev is not None:
            self.v = math.hypot(x - self._prev[0], y - self._prev[1]) / dt
        self._prev = pose
        d = np.asarray(r)
        ex = self._sx + d * self._sc
        ey = self._sy + d * self._ss
        ok = d < self.cfg.reach
        lx, ly, lok = list(ex), list(ey), list(ok)
        for a, b in self._pairs:  # a surface seen by both discs continues through the gap
            near = bool(ok[a] and ok[b]) and math.hypot(ex[a] - ex[b], ey[a] - ey[b]) < 0.6
            for t in (1.0 / 3.0, 2.0 / 3.0):
                lx.append(ex[a] + t * (ex[b] - ex[a]))
                ly.append(ey[a] + t * (ey[b] - ey[a]))
                lok.append(near)
        c, s = math.cos(th), math.sin(th)
        k = self._k
        px, py = np.asarray(lx), np.asarray(ly)
        self._buf[k, :, 0] = x + c * px - s * py
        self._buf[k, :, 1] = y + s * px + c * py
        self._ok[k] = lok
        self._k = (k + 1) % self._slots

    def free_arc(self, pose: Pose, u: float, w: float) -> float:
        """Arc length the robot disc can travel along curvature w/u before touching an echo."""
        cfg = self.cfg
        p = self._buf[self._ok]
        if p.shape[0] == 0:
            return math.inf
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        dx, dy = p[:, 0] - x, p[:, 1] - y
        px = c * dx + s * dy
        py = -s * dx + c * dy
        rm = cfg.radius
        kappa = w / u if u > 1e-6 else 0.0
        if abs(kappa) < 1e-3:  # straight line
            h = np.sqrt(np.maximum(rm * rm - py * py, 0.0))
            hit = (np.abs(py) < rm) & (px + h > 0.0)  # the disc would still overlap it ahead
            if not hit.any():
                return math.inf
            sh = px[hit] - h[hit]
        else:
            if kappa < 0.0:  # mirror a right turn onto a left turn
                py, kappa = -py, -kappa
            rc = 1.0 / kappa  # turn centre (0, rc)
            qy = py - rc
            q = np.hypot(px, qy)
            e = q - rc
            psi = np.arctan2(px, -qy)  # angle travelled around the centre to reach the point
            h = np.sqrt(np.maximum(rm * rm - e * e, 0.0))
            hit = (np.abs(e) < rm) & (rc * psi + h > 0.0)
            if not hit.any():
                return math.inf
            sh = rc * psi[hit] - h[hit]
        return max(float(sh.min()), 0.0)

    def limit(self, pose: Pose, u: float, w: float) -> float:
        """The largest speed <= u that can stop within the free arc (see module docstring)."""
        cfg = self.cfg
        if not cfg.enabled or u <= 0.0:
            self.free = math.inf
            return u
        # the robot still moves at its measured speed v: its path bends with w / v until the
        # new command takes effect, so both arcs must be free
        s = self.free_arc(pose, u, w)
        if self.v > u + 0.02:
            s = min(s, self.free_arc(pose, self.v, w))
        self.free = s = s - cfg.stop_margin
        if s <= 0.0:
            return 0.0
        a, tau = cfg.decel, cfg.latency
        return min(u, a * (math.sqrt(tau * tau + 2.0 * s / a) - tau))
