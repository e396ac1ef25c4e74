"""Speed and acceleration limits, applied last to every velocity command whatever its source."""

from __future__ import annotations

from dataclasses import dataclass


def _clamp(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


@dataclass
class VelocityLimiter:
    max_v: float
    max_w: float
    accel: float
    rot_accel: float
    v: float = 0.0  # last output
    w: float = 0.0

    def reset(self, v: float = 0.0, w: float = 0.0) -> None:
        self.v, self.w = v, w

    def apply(self, v: float, w: float, dt: float) -> tuple[float, float]:
        """Clamp to |v| <= max_v, |w| <= max_w, then slew-limit from the previous output."""
        v = _clamp(v, -self.max_v, self.max_v)
        w = _clamp(w, -self.max_w, self.max_w)
        dt = max(dt, 0.0)
        dv, dw = self.accel * dt, self.rot_accel * dt
        self.v = _clamp(v, self.v - dv, self.v + dv)
        self.w = _clamp(w, self.w - dw, self.w + dw)
        return self.v, self.w
