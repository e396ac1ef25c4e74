from __future__ import annotations

import math

import pytest

from protocol import params_for


@pytest.fixture(scope="session")
def poses():  # type: ignore[no-untyped-def]
    return params_for("p2dx").sonars


def corridor_ranges(poses, y: float, theta: float, half: float = 0.7, rmax: float = 5.0):  # type: ignore[no-untyped-def]
    """Exact ranges to two infinite walls y = +-half, robot at (0, y, theta) (test geometry)."""
    out = []
    for p in poses:
        py = y + p.x * math.sin(theta) + p.y * math.cos(theta)
        s = math.sin(theta + p.heading)
        if s > 1e-9:
            r = (half - py) / s
        elif s < -1e-9:
            r = (-half - py) / s
        else:
            r = rmax
        out.append(min(r, rmax) if r > 0 else rmax)
    return out
