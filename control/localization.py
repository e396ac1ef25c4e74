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
    gain: float = 0.05  # complementary-filter gain per wall measurement
    grid: float = 0.5 * math.pi


class HeadingCorrector:
    def __init__(self, config: HeadingFixConfig | None = None) -> None:
        self.cfg = config or HeadingFixConfig()
        self.reset()

    def reset(self) -> None:
        self.prev: Pose | None = None
        self.pose: Pose = (0.0, 0.0, 0.0)
        self.axis0 = 0.0

    def update(self, odom: Pose) -> Pose:
        """Re-integrate the odometry increment with the corrected heading."""
        if self.prev is None:
            self.prev = odom
            self.pose = odom
            self.axis0 = odom[2]
            return odom
        px, py, pth = self.prev
        dx, dy = odom[0] - px, odom[1] - py
        c, s = math.cos(pth), math.sin(pth)
        fwd, lat = c * dx + s * dy, -s * dx + c * dy  # increment in the odometry robot frame
        dth = _wrap(odom[2] - pth)
        x, y, th = self.pose
        # rotate the increment by the heading correction (corrected - odometric)
        corr = _wrap(th - pth)
        cc, sc = math.cos(pth + corr), math.sin(pth + corr)
        self.pose = (x + cc * fwd - sc * lat, y + sc * fwd + cc * lat, _wrap(th + dth))
        self.prev = odom
        return self.pose

    def observe_wall(self, phi: float) -> None:
        """A straight wall at heading phi relative to the robot (phi > 0: robot turned left of
        the wall direction): pull the heading towards the grid direction nearest the wall."""
        cfg = self.cfg
        if not cfg.enabled:
            return
        x, y, th = self.pose
        psi = th - phi - self.axis0  # wall direction in the start frame
        snapped = round(psi / cfg.grid) * cfg.grid
        e = _wrap(snapped - psi)
        if abs(e) <= cfg.snap_tol:
            self.pose = (x, y, _wrap(th + cfg.gain * e))
