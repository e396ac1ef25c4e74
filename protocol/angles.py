"""The one angle wrap of the project (protocol, control, sim_firmware all use it)."""

from __future__ import annotations

import math

_TWO_PI = 2.0 * math.pi


def wrap_angle(a: float) -> float:
    """Wrap to (-pi, pi]. Exact for angles already in range (no sin/cos round trip)."""
    a = math.fmod(a, _TWO_PI)
    if a <= -math.pi:
        a += _TWO_PI
    elif a > math.pi:
        a -= _TWO_PI
    return a
