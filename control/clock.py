"""A monotonic clock in simulated seconds: ``now() = scale * (monotonic() - origin)``.

Everything in the daemon (loop period, SIP timeout, dead-man, backoff, goal timeout) and in the
emulator (SIP period, watchdog, UART pacing) is expressed in simulated seconds; only this class
converts to wall time. With scale 1 it is plain wall time. The one clock of the project.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field


@dataclass
class ScaledClock:
    scale: float = 1.0
    _origin: float = field(default_factory=time.monotonic)

    def __post_init__(self) -> None:
        if self.scale <= 0:
            raise ValueError("time scale must be > 0")

    def now(self) -> float:
        """Simulated seconds since the clock was created."""
        return (time.monotonic() - self._origin) * self.scale

    def to_wall(self, sim_seconds: float) -> float:
        return sim_seconds / self.scale

    def real_delay(self, sim_dt: float) -> float:
        """Wall seconds until ``sim_dt`` simulated seconds from now (0 if in the past)."""
        return max(0.0, sim_dt / self.scale)

    def sleep_until(self, t: float, stop: threading.Event | None = None) -> bool:
        """Sleep until simulated time ``t``; returns False early if ``stop`` gets set."""
        delay = self.to_wall(t - self.now())
        if delay <= 0:
            return stop is None or not stop.is_set()
        if stop is None:
            time.sleep(delay)
            return True
        return not stop.wait(delay)
