"""Safety governor on the fused command (PROPOSAL, not in the paper; applied after the DIFs).

Bounds the speed u so that the robot can always stop before the first echo point it would
touch while following the commanded arc (curvature w/u): with decel a and one control period
of latency tau, the stop distance u tau + u^2 / 2a must not exceed the free arc length s,
i.e. u <= a (sqrt(tau^2 + 2 s / a) - tau). w is left alone (the robot is a disc, so turning in
place never makes contact) except while the robot rolls to a stop: then its path bends ever
tighter, and a turn into a surface waits until it has stopped (``steer``). Echo points of
the last ``keep`` s are remembered in the odometry frame, so a box corner that leaves the
front discs and falls into the sonar gaps between the 50 and 90 deg discs (or a surface
lost to specular reflection) still bounds the speed. A robot that is not translating ages
them slowly and forgets at once only those a disc of the current sweep sees past: what it
stands or turns beside in a gap stays (control/README, twenty-first round). A surface seen
only abeam is extrapolated into the 50-90 deg gap (its end is invisible there), and once the
free arc is nearly used up the robot only turns until it opens up again (no creeping on echo
points that lie a few cm off the real surface). An echo point the disc already touches blocks
only a motion towards it: a robot that ended up against a wall may always drive away from it.
"""

from __future__ import annotations

import math
from array import array
from collections import deque
from dataclasses import dataclass

from .perception import Perception
from .sonar_beam import beam_model

Pose = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class GovernorConfig:
    enabled: bool = True
    radius: float = 0.26  # m, robot disc (0.25 + 5 mm contact skin) + 5 mm
    stop_margin: float = 0.04  # m, free arc length kept when stopped
    decel: float = 0.3  # m/s^2, trans_decel (protocol geometry, MobileSim default)
    latency: float = 0.1  # s, one control period before the command takes effect
    keep: float = 1.5  # s, echo-point memory
    # not translating (below still_speed: stopped, or turning in place) the memory ages at
    # still_rate only: a box corner turned slowly into the 57-83 deg gap, or one the robot was
    # stopped beside, is still there when the robot drives on
    still_speed: float = 0.05  # m/s
    still_rate: float = 0.25  # (1 = plain time)
    # ... and an echo point a disc of this sweep sees through (a reading beyond it, the point
    # within the disc's lobe: see_angle x the model's half-angle, or see_tol aside) is
    # forgotten at once: what stays is what the ring cannot see (the 50-90 deg gaps), not a
    # passer-by that has left. A Polaroid disc's silence may be a specular wall: only its
    # echoes clear (docs/sonar-models.md)
    see_through: bool = True
    see_margin: float = 0.10  # m, a point this much short of the reading is seen through
    see_angle: float = 0.75
    see_tol: float = 0.01  # m (a single ray's lobe)
    # ... within this distance of the centre (beyond the stop horizon, radius + 0.22 m at full
    # speed, the memory bounds nothing yet; it ages as before), which keeps the test cheap
    see_reach: float = 0.6  # m
    see_repeat: float = 0.02  # m, cells: a new point in a stored one's cell is not stored again
    reach: float = 0.9  # m, echoes stored (0.45 m travel in keep + stop horizon)
    # wall end in the 50-90 deg gap (PROPOSAL, README): while the 90 deg disc sees a surface
    # and the 50 deg ray passes it without an echo, the surface may still run on (its end is
    # invisible to the specular discs): it is extrapolated along its recent echoes up to the
    # 50 deg ray, at most edge_ext, so the disc does not cut round an unseen outside corner
    edge_ext: float = 0.35  # m (0 = off)
    edge_keep: float = 1.0  # s, 90 deg echoes used for the surface direction
    # no creeping: once the free arc falls below creep_stop the robot only turns until it
    # exceeds creep_go (echo points are a few cm off the surface; inching on them touches)
    creep_stop: float = 0.06  # m (0 = off)
    creep_go: float = 0.12  # m
    # no curling in: while the robot rolls to a stop its path bends ever tighter (w / v with v
    # falling), so a turn towards a surface abeam touches it on the last few cm; the turn waits
    # until the robot has stopped when that bent stop path touches and a straight one does not
    curl: bool = True


class SafetyGovernor:
    def __init__(
        self,
        perception: Perception,
        config: GovernorConfig | None = None,
        sonar_model: str = "cone",
    ) -> None:
        self.cfg = config or GovernorConfig()
        ring = self.ring = perception.ring
        n = len(ring.idx)
        beam = beam_model(sonar_model)
        self._tan_see = math.tan(self.cfg.see_angle * beam.half_angle)
        self._echo_only = beam.critical_angle is not None  # silence may be specular loss
        self._r_max = perception.cfg.r_max
        # gap pairs: the front 50 deg and 90 deg discs on each side (no disc sees 57-83 deg)
        deg = [math.degrees(h) for h in ring.h]
        front = [k for k in range(n) if ring.x[k] > 0.0]
        self._pairs = [
            (a, b)
            for sgn in (1.0, -1.0)
            for a in front
            for b in front
            if abs(deg[a] - 50.0 * sgn) < 5.0 and abs(deg[b] - 90.0 * sgn) < 5.0
        ]
        self.reset()

    def reset(self) -> None:
        # echo points in the odometry frame, oldest first: time, x, y as packed doubles (compact:
        # free_arc scans them every step, and the daemon runs it with cold caches)
        self._pt, self._px, self._py = array("d"), array("d"), array("d")
        self.t = 0.0
        self.free = math.inf
        self.v = 0.0  # m/s, speed measured from the odometry
        self._prev: Pose | None = None
        self.held = False  # stopped by the creep rule
        self._side: dict[int, deque[tuple[float, float, float]]] = {
            b: deque() for _, b in self._pairs
        }

    def observe(self, r: list[float], pose: Pose, dt: float) -> None:
        """Store this sweep's echo points (used sonars, clipped ranges) in the odometry frame."""
        cfg, ring = self.cfg, self.ring
        x, y, th = pose
        if self._prev is not None and dt > 0.0:
            self.v = math.hypot(x - self._prev[0], y - self._prev[1]) / dt
        self._prev = pose
        still = self.v < cfg.still_speed
        self.t += dt * cfg.still_rate if still else dt
        pt = self._pt
        n = 0
        while n < len(pt) and self.t - pt[n] > cfg.keep:
            n += 1
        if n:
            del pt[:n], self._px[:n], self._py[:n]
        c, s = math.cos(th), math.sin(th)
        if still and cfg.see_through and pt:
            self._forget_seen_through(r, x, y, c, s)
        t = self.t
        reach = cfg.reach
        old = len(pt)
        add_t, add_x, add_y = pt.append, self._px.append, self._py.append  # _add, inlined
        loc: dict[int, tuple[float, float]] = {}
        for k, (d, (sx, sy, sc, ss)) in enumerate(zip(r, ring.rays, strict=True)):
            if d < reach:
                lx, ly = sx + d * sc, sy + d * ss
                loc[k] = (lx, ly)
                add_t(t)
                add_x(x + c * lx - s * ly)
                add_y(y + s * lx + c * ly)
        for a, b in self._pairs:  # a surface seen by both discs continues through the gap
            if a in loc and b in loc:
                (ax, ay), (bx, by) = loc[a], loc[b]
                if math.hypot(ax - bx, ay - by) < 0.6:
                    for f in (1.0 / 3.0, 2.0 / 3.0):
                        lx, ly = ax + f * (bx - ax), ay + f * (by - ay)
                        self._add(t, x + c * lx - s * ly, y + s * lx + c * ly)
            side = self._side[b]
            while side and t - side[0][0] > cfg.edge_keep:
                side.popleft()
            if b not in loc:
                side.clear()
                continue
            bx, by = loc[b]
            px, py = x + c * bx - s * by, y + s * bx + c * by
            side.append((t, px, py))
            if cfg.edge_ext > 0.0 and a not in loc:
                self._extrapolate(side, pose, c, s, a)
        if still and cfg.see_through and old:
            self._drop_repeats(old)

    def _forget_seen_through(self, r: list[float], x: float, y: float, c: float, s: float) -> None:
        """Drop the stored points within see_reach that a disc of this sweep sees past. Plain
        Python: a few dozen points, where numpy's per-call cost would dominate."""
        cfg = self.cfg
        reach2 = cfg.see_reach * cfg.see_reach
        tan, tol, margin = self._tan_see, cfg.see_tol, cfg.see_margin
        r_max = self._r_max if self._echo_only else math.inf
        discs = [
            (sx, sy, sc, ss, d - margin)
            for d, (sx, sy, sc, ss) in zip(r, self.ring.rays, strict=True)
            if d < r_max
        ]
        gone: list[int] = []
        for i, (qx, qy) in enumerate(zip(self._px, self._py, strict=True)):
            dx, dy = qx - x, qy - y
            if dx * dx + dy * dy >= reach2:
                continue
            lx, ly = c * dx + s * dy, c * dy - s * dx  # robot frame
            for sx, sy, sc, ss, lim in discs:
                ax, ay = lx - sx, ly - sy
                along = ax * sc + ay * ss
                if 0.0 < along < lim and abs(ay * sc - ax * ss) <= max(along * tan, tol):
                    gone.append(i)
                    break
        if gone:
            self._remove(gone)

    def _drop_repeats(self, old: int) -> None:
        """Drop this step's points (from index ``old`` on) that fall in a see_repeat cell
        holding a stored one (a standing robot's gap points, derived again every sweep)."""
        px, py = self._px, self._py
        k = 1.0 / self.cfg.see_repeat
        cells = {(round(px[i] * k), round(py[i] * k)) for i in range(old)}
        gone = [i for i in range(old, len(px)) if (round(px[i] * k), round(py[i] * k)) in cells]
        if gone:
            self._remove(gone)

    def _remove(self, gone: list[int]) -> None:
        """Delete the stored points at the (ascending) indexes ``gone``."""
        for a in (self._pt, self._px, self._py):
            for i in reversed(gone):
                del a[i]

    def _add(self, t: float, x: float, y: float) -> None:
        self._pt.append(t)
        self._px.append(x)
        self._py.append(y)

    def _extrapolate(
        self, side: deque[tuple[float, float, float]], pose: Pose, c: float, s: float, a: int
    ) -> None:
        """Points along the side surface from its newest echo up to the 50 deg ray (odom frame);
        ``c, s``: cos and sin of the heading, from observe()."""
        cfg, ring = self.cfg, self.ring
        x, y, th = pose
        _, px, py = side[-1]
        ex, ey = c, s  # direction: the heading, or the echoes' line
        _, qx, qy = side[0]
        n = math.hypot(px - qx, py - qy)
        if n > 0.1 and (px - qx) * ex + (py - qy) * ey > 0.7 * n:
            ex, ey = (px - qx) / n, (py - qy) / n
        # the 50 deg ray: origin o, direction d; crossing of p + s e with o + r d
        ox, oy = x + c * ring.x[a] - s * ring.y[a], y + s * ring.x[a] + c * ring.y[a]
        dx, dy = math.cos(th + ring.h[a]), math.sin(th + ring.h[a])
        den = ex * dy - ey * dx
        reach = cfg.edge_ext
        if abs(den) > 1e-6:
            sc = ((ox - px) * dy - (oy - py) * dx) / den
            if sc > 0.0:
                reach = min(reach, sc)
        k = 1
        while 0.05 * k <= reach:
            self._add(self.t, px + 0.05 * k * ex, py + 0.05 * k * ey)
            k += 1

    def free_arc(self, pose: Pose, u: float, w: float, horizon: float = math.inf) -> float:
        """Arc length the robot disc can travel along curvature w/u before touching an echo
        (points farther than radius + horizon from the centre are skipped)."""
        rm = self.cfg.radius
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        kappa = w / u if u > 1e-6 else 0.0
        sign = 1.0
        if kappa < 0.0:  # mirror a right turn onto a left turn
            kappa, sign = -kappa, -1.0
        straight = kappa < 1e-3
        rc = 0.0 if straight else 1.0 / kappa  # turn centre (0, rc)
        lim2 = (rm + horizon) ** 2
        rm2 = rm * rm
        sqrt, hypot, atan2 = math.sqrt, math.hypot, math.atan2
        best = math.inf
        for qx, qy in zip(self._px, self._py, strict=True):
            dx, dy = qx - x, qy - y
            if dx * dx + dy * dy > lim2:
                continue
            px = c * dx + s * dy
            py = sign * (c * dy - s * dx)
            if straight:
                if abs(py) >= rm:
                    continue
                h = sqrt(rm2 - py * py)
                if px + h <= 0.0:  # behind: the disc never overlaps it again
                    continue
                sh = px - h
            else:
                e = hypot(px, py - rc) - rc
                if abs(e) >= rm:
                    continue
                h = sqrt(rm2 - e * e)
                psi = atan2(px, rc - py)  # angle travelled around the centre
                if rc * psi + h <= 0.0:
                    continue
                sh = rc * psi - h
            if sh < 0.0 and px <= 0.0:
                continue  # touched already, and the motion starts away from it (no deeper)
            if sh < best:
                best = sh
        return max(best, 0.0)

    def limit(self, pose: Pose, u: float, w: float) -> float:
        """The largest speed <= u that can stop within the free arc (see module docstring)."""
        cfg = self.cfg
        if not cfg.enabled or u <= 0.0:
            self.free = math.inf
            return u
        a, tau = cfg.decel, cfg.latency
        vmax = max(u, self.v)
        horizon = vmax * tau + vmax * vmax / (2.0 * a) + cfg.stop_margin  # beyond: no effect
        # the robot still moves at its measured speed v: its path bends with w / v until the
        # new command takes effect, so both arcs must be free
        s = self.free_arc(pose, u, w, horizon)
        if self.v > u + 0.02:
            s = min(s, self.free_arc(pose, self.v, w, horizon))
        self.free = s = s - cfg.stop_margin
        if cfg.creep_stop > 0.0:
            self.held = s < (cfg.creep_go if self.held else cfg.creep_stop)
            if self.held:
                return 0.0
        if s <= 0.0:
            return 0.0
        return min(u, a * (math.sqrt(tau * tau + 2.0 * s / a) - tau))

    def steer(self, pose: Pose, u: float, w: float) -> float:
        """The turn rate to command with speed ``u`` (after ``limit``). Told to stop (u = 0)
        at the measured speed v, the robot rolls d = v tau + v^2 / 2a more while turning for
        tau + v / a: along the mean curvature of that stop, not w / v. If that path touches an
        echo within d and a straight stop does not, w = 0 until the robot has stopped."""
        cfg, v = self.cfg, self.v
        if not (cfg.enabled and cfg.curl) or u > 0.0 or w == 0.0 or v < cfg.still_speed:
            return w
        a, tau = cfg.decel, cfg.latency
        d = v * tau + v * v / (2.0 * a)
        kappa = w * (tau + v / a) / d  # heading turned during the stop over its length
        bent = self.free_arc(pose, 1.0, kappa, d)
        if bent >= d:
            return w
        return 0.0 if self.free_arc(pose, 1.0, 0.0, d) >= d else w
