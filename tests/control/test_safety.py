"""Safety governor (control/safety.py): the stop-distance bound on u."""

from __future__ import annotations

import math
import random

import pytest

from control.harness import run_episode
from control.perception import Perception, PerceptionConfig
from control.safety import GovernorConfig, SafetyGovernor
from control.worldgen import generate_world
from tests.control.conftest import corridor_ranges


class Reckless:
    """Full speed with random turns, only the governor between it and the walls."""

    def __init__(self, poses, seed: int) -> None:  # type: ignore[no-untyped-def]
        self.perception = Perception(poses, PerceptionConfig())
        self.gov = SafetyGovernor(self.perception)
        self.seed = seed
        self.reset()

    def reset(self) -> None:
        self.rng = random.Random(self.seed)
        self.w = 0.0
        self.gov.reset()

    def step(self, ranges, pose, goal, dt):  # type: ignore[no-untyped-def]
        if self.rng.random() < 0.1:
            self.w = self.rng.uniform(-1.0, 1.0)
        r = self.perception.features(ranges).r
        self.gov.observe(r, pose, dt)
        return self.gov.limit(pose, 0.3, self.w), self.w, None


def test_stops_before_a_wall_ahead(poses) -> None:  # type: ignore[no-untyped-def]
    p = Perception(poses, PerceptionConfig())
    g = SafetyGovernor(p)
    far = [3.0] * 16
    g.observe(p.features(far).r, (0.0, 0.0, 0.0), 0.1)
    assert g.limit((0.0, 0.0, 0.0), 0.3, 0.0) == 0.3
    near = [3.0] * 16
    near[3] = near[4] = 0.12  # wall 0.29 m ahead of the centre: 4 cm to the body
    g.reset()
    g.observe(p.features(near).r, (0.0, 0.0, 0.0), 0.1)
    assert g.limit((0.0, 0.0, 0.0), 0.3, 0.0) == 0.0
    assert g.limit((0.0, 0.0, 0.0), 0.0, 1.0) == 0.0  # turning in place is not limited


def test_parallel_corridor_walls_do_not_brake(poses) -> None:  # type: ignore[no-untyped-def]
    p = Perception(poses, PerceptionConfig())
    g = SafetyGovernor(p, GovernorConfig())
    for _ in range(20):
        g.observe(p.features(corridor_ranges(poses, 0.0, 0.0, half=0.35)).r, (0, 0, 0), 0.1)
    assert g.limit((0.0, 0.0, 0.0), 0.3, 0.0) == pytest.approx(0.3)
    assert g.free_arc((0.0, 0.0, 0.0), 0.3, 0.0) == math.inf
    assert g.free_arc((0.0, 0.0, 0.0), 0.3, 0.6) < 0.5  # curving into the left wall


@pytest.mark.parametrize("seed", [3, 8])
def test_reckless_driver_never_touches_a_wall(poses, seed: int) -> None:  # type: ignore[no-untyped-def]
    world = generate_world(seed)
    ep = run_episode(world, Reckless(poses, seed), seed=seed, noise=True, max_time=60.0)
    assert ep.metrics.collisions == 0
    assert ep.metrics.distance > 2.0  # it did move
    assert math.isfinite(ep.metrics.safety)
