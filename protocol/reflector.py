"""State reflection + keep-alive, ARIA style (docs/protocol.md §2.4).

Every cycle: send VEL/RVEL when their encoded value changed; while motion is active re-send both
at least every ``refresh`` seconds; if nothing at all went out this cycle, send PULSE. The firmware
watchdog (2 s) therefore never fires while the host is healthy. ``RobotSession`` owns one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from . import commands_si


@dataclass
class Reflector:
    refresh: float = 0.5
    _vel: bytes | None = None
    _rvel: bytes | None = None
    _last_motion: float = -math.inf

    def reset(self) -> None:
        """Forget what the robot was told (after a reconnect everything is re-sent)."""
        self._vel = self._rvel = None
        self._last_motion = -math.inf

    def cycle(self, v: float, w: float, motion: bool, now: float) -> list[bytes]:
        vel, rvel = commands_si.vel(v), commands_si.rvel(w)
        out: list[bytes] = []
        stale = (motion or v != 0.0 or w != 0.0) and now - self._last_motion >= self.refresh
        if vel != self._vel or stale:
            out.append(vel)
        if rvel != self._rvel or stale:
            out.append(rvel)
        if out:
            self._vel, self._rvel, self._last_motion = vel, rvel, now
        else:
            out.append(commands_si.pulse())
        return out
