from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest

from protocol import params_for
from sim_firmware.sonar import SonarModel, SonarNoise
from sim_firmware.world import World

Segment = tuple[float, float, float, float]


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


def walls_world(walls: Sequence[Segment]) -> World:
    """A world of just these segments (x1, y1, x2, y2), metres."""
    return World(np.array(walls, dtype=float))


def emulator_sonar(seed: int | None = None) -> SonarModel:
    """The emulator's p2dx ring: exact cone-min ranges, or realistic noise seeded by ``seed``."""
    p = params_for("p2dx")
    if seed is None:
        return SonarModel(p, SonarNoise())
    return SonarModel(p, SonarNoise.realistic(), np.random.default_rng(seed))
