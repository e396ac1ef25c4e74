"""Dead-end memory (extension, not in the paper; README).

A purely reactive architecture loops between a dead end that points at the goal and the
junction in front of it: at every phase change the goal seeker is reactivated and the
goal-side opening pulls the robot back in. This remembers where U-turns happened (heading
reversed by more than ``turn`` within ``window`` s, less than ``travel`` m travelled, front
blocked at some point) and reports whether the goal direction points at a remembered one.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from dataclasses import dataclass

Pose = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class MemoryConfig:
    enabled: bool = True
    window: float = 8.0  # s
    turn: float = math.radians(150.0)
    travel: float = 3.0  # m
    blocked: float = 0.7  # m, path clearance that counts as "front blocked"
    radius: float = 0.8  # m, a remembered dead end blocks bearings passing this close
    reach: float = 12.0  # m, ... up to this distance
    cone: float = math.radians(30.0)


class DeadEndMemory:
    def __init__(self, config: MemoryConfig | None = None) -> None:
        self.cfg = config or MemoryConfig()
        self.reset()

    def reset(self) -> None:
        self.hist: deque[tuple[float, float, float, float, float]] = deque()
        self.t = 0.0
        self.points: list[tuple[float, float]] = []

    def update(self, pose: Pose, d_path: float, dt: float) -> bool:
        """Record one sample; True when a new dead end was recognised."""
        cfg = self.cfg
        if not cfg.enabled:
            return False
        self.t += dt
        x, y, th = pose
        self.hist.append((self.t, x, y, th, d_path))
        while self.hist and self.t - self.hist[0][0] > cfg.window:
            self.hist.popleft()
        h = self.hist
        if len(h) < 10:
            return False
        th0 = h[0][3]
        if abs(math.atan2(math.sin(th - th0), math.cos(th - th0))) < cfg.turn:
            return False
        pts = list(h)
        dist = sum((math.hypot(b[1] - a[1], b[2] - a[2]) for a, b in itertools.pairwise(pts)), 0.0)
        kmin = min(range(len(pts)), key=lambda i: pts[i][4])
        if dist > cfg.travel or h[kmin][4] > cfg.blocked:
            return False
        self.points.append((h[kmin][1], h[kmin][2]))
        h.clear()
        return True

    def add(self, x: float, y: float) -> None:
        """Remember a dead end found another way (e.g. the navigator's stuck detector)."""
        if self.cfg.enabled:
            self.points.append((x, y))

    def blocks(self, pose: Pose, bearing: float, distance: float = math.inf) -> bool:
        """Does the direction ``bearing`` (robot frame) lead towards a remembered dead end
        before ``distance`` (the goal's)? A dead end beyond the goal is not in the way."""
        cfg = self.cfg
        x, y, th = pose
        for px, py in self.points:
            dx, dy = px - x, py - y
            d = math.hypot(dx, dy)
            if d > cfg.reach or d >= distance:
                continue
            if d < cfg.radius:
                continue  # still at the dead end: the U-turn is under way
            b = math.atan2(dy, dx) - th - bearing
            b = math.atan2(math.sin(b), math.cos(b))
            if abs(b) < cfg.cone + math.asin(min(cfg.radius / d, 1.0)):
                return True
        return False
