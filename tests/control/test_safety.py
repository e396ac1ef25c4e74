"""Safety governor (control/safety.py): the stop-distance bound on u."""

from __future__ import annotations

import math
import random

import pytest

from control.perception import Perception, PerceptionConfig
from control.safety import GovernorConfig, SafetyGovernor
from sim_firmware.lab.harness import run_episode
from sim_firmware.lab.worldgen import generate_world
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


def test_a_robot_touching_a_wall_may_drive_away_from_it(poses) -> None:  # type: ignore[no-untyped-def]
    """Echo points inside the disc (a wall 1 cm from the body, sonar noise) block only a motion
    towards them: facing away, straight or turning, the arc is free; facing the wall it is
    not. (Before: every motion was blocked, and the robot spun in place until its time ran out,
    seen on classic polaroid runs.)"""
    p = Perception(poses, PerceptionConfig())
    g = SafetyGovernor(p)
    ranges = [3.0] * 16
    ranges[7] = ranges[8] = 0.109  # the two right discs: the wall at y = -0.245, rm = 0.26
    g.observe(p.features(ranges).r, (0.0, 0.0, 0.0), 0.1)
    assert g.free_arc((0.0, 0.0, -0.5 * math.pi), 0.3, 0.0) == 0.0  # into the wall
    assert g.free_arc((0.0, 0.0, 0.5 * math.pi), 0.3, 0.0) == math.inf  # away from it
    assert g.free_arc((0.0, 0.0, 0.5 * math.pi), 0.3, 0.5) == math.inf  # away, curving
    assert g.free_arc((0.0, 0.0, 0.5 * math.pi), 0.3, -0.5) == math.inf
    assert g.limit((0.0, 0.0, 0.5 * math.pi), 0.3, 0.0) == pytest.approx(0.3)
    assert g.limit((0.0, 0.0, -0.5 * math.pi), 0.3, 0.0) == 0.0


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


def _along_a_surface(g: SafetyGovernor, p: Perception, steps: int) -> tuple[float, float, float]:
    """Drive +x at 0.03 m/step beside a surface on the right that the -90 deg discs see at
    0.3 m and that the -50 deg disc never sees (its end lies in the 50-90 deg gap)."""
    pose = (0.0, 0.0, 0.0)
    for i in range(steps):
        pose = (0.03 * i, 0.0, 0.0)
        r = [3.0] * 16
        r[7] = r[8] = 0.3
        g.observe(p.features(r).r, pose, 0.1)
    return pose


def test_surface_seen_only_abeam_is_extrapolated_into_the_gap(poses) -> None:  # type: ignore[no-untyped-def]
    """A right turn round the end of a surface seen only by the 90 deg disc: the governor
    assumes the surface may run on up to the 50 deg ray (gen19-3: the disc clipped a wall end
    it never saw); without the extrapolation the turn looks free."""
    p = Perception(poses, PerceptionConfig())
    on, off = SafetyGovernor(p), SafetyGovernor(p, GovernorConfig(edge_ext=0.0))
    pose = _along_a_surface(on, p, 10)
    _along_a_surface(off, p, 10)
    turn_on = on.free_arc(pose, 0.3, -0.6)
    turn_off = off.free_arc(pose, 0.3, -0.6)
    assert turn_on < 0.5 * turn_off
    assert on.free_arc(pose, 0.3, 0.0) == math.inf  # straight on, beside it: still free


def test_no_creeping_onto_an_obstacle(poses) -> None:  # type: ignore[no-untyped-def]
    """Once the free arc falls below creep_stop the governor holds u = 0 (the robot may only
    turn) until the free arc exceeds creep_go: gen29-11 inched into a box on echo points that
    sat 2 cm off its corner."""
    p = Perception(poses, PerceptionConfig())
    g = SafetyGovernor(p)
    pose = (0.0, 0.0, 0.0)

    def ahead(d: float, dt: float = 0.1) -> float:
        r = [3.0] * 16
        r[3] = r[4] = d  # a surface straight ahead of the +-10 deg discs
        g.observe(p.features(r).r, pose, dt)
        return g.limit(pose, 0.3, 0.0)

    assert ahead(0.19) > 0.0 and not g.held  # about 5 cm free: slow, not held
    assert ahead(0.15) == 0.0 and g.held  # 1-2 cm free: held
    for _ in range(20):  # the close echoes age out of the memory (keep 1.5 s) ...
        u = ahead(0.19)
    assert u == 0.0 and g.held  # ... but 5 cm is below creep_go: still held
    for _ in range(20):
        u = ahead(0.4)
    assert u > 0.0 and not g.held  # clear again


def test_a_corner_left_in_the_sonar_gap_is_not_forgotten_while_turning(poses) -> None:  # type: ignore[no-untyped-def]
    """A box corner seen once by the -50 deg disc, then turned (slowly, in place) into the
    57-83 deg gap where no disc sees it: after keep (1.5 s) of turning in place it is still
    remembered (the memory ages slowly then), so the arc towards it is bounded (clutter17-4,
    cone: turned for 0.8 s, then drove into it); aged by plain time it is forgotten. Once
    the robot has moved on it no longer bounds the way."""
    p = Perception(poses, PerceptionConfig())
    on, off = SafetyGovernor(p), SafetyGovernor(p, GovernorConfig(still_rate=1.0))
    for g in (on, off):
        r = [3.0] * 16
        r[6] = 0.12  # corner at bearing -48 deg, 0.285 m from the centre
        g.observe(p.features(r).r, (0.0, 0.0, 0.0), 0.1)
        for k in range(1, 31):  # 3 s turning left to 15 deg: the corner at -63 deg, unseen
            seen = 0.5 * k <= 7.0  # ... once it has left the -50 deg disc's 7.5 deg cone
            g.observe(
                p.features(r if seen else [3.0] * 16).r, (0.0, 0.0, math.radians(0.5 * k)), 0.1
            )
    pose = (0.0, 0.0, math.radians(15.0))
    assert on.free_arc(pose, 0.3, -0.6) < 0.2
    assert off.free_arc(pose, 0.3, -0.6) == math.inf
    for k in range(1, 11):  # drive 0.5 m on: out of blind_reach, dropped
        on.observe(p.features([3.0] * 16).r, (0.05 * k, 0.0, 0.0), 0.1)
    assert on.free_arc((0.5, 0.0, 0.0), 0.3, -0.6) == math.inf


def test_no_curling_into_a_surface_while_rolling_to_a_stop(poses) -> None:  # type: ignore[no-untyped-def]
    """Held at u = 0 while still rolling at 0.2 m/s, a left turn would bend the last ~9 cm of
    the stop into an echo 0.15 m ahead of the 50 deg disc (trap17-7, ray, planned: turned into
    a box corner on the rolling stop): the turn waits (w = 0). Turning away, stopped, or with
    the check off, w is left alone."""
    p = Perception(poses, PerceptionConfig())
    r = [3.0] * 16
    r[1] = 0.15  # the 50 deg disc: an echo 0.31 m from the centre, 5 cm off the body

    def rolling(cfg: GovernorConfig | None = None, v: float = 0.2) -> SafetyGovernor:
        g = SafetyGovernor(p, cfg)
        g.observe(p.features([3.0] * 16).r, (0.0, 0.0, 0.0), 0.1)
        g.observe(p.features(r).r, (0.1 * v, 0.0, 0.0), 0.1)  # speed from odometry: v
        return g

    pose = (0.02, 0.0, 0.0)
    g = rolling()
    assert g.steer(pose, 0.0, 0.6) == 0.0  # the rolling stop would curl into it
    assert g.steer(pose, 0.0, -0.6) == -0.6  # turning away bends the stop away from it
    still = rolling(v=0.0)
    assert still.steer((0.0, 0.0, 0.0), 0.0, 0.6) == 0.6  # stopped: turning in place is free
    off = rolling(GovernorConfig(curl=False))
    assert off.steer(pose, 0.0, 0.6) == 0.6


def test_a_stopped_robot_keeps_what_it_cannot_see_and_forgets_what_it_sees_through(poses) -> None:  # type: ignore[no-untyped-def]
    """Stopped (not translating), the memory ages slowly, so an echo left in the 50-90 deg
    gap outlasts keep (clutter17-2, ray: held beside a corner for 2 s, its echo expired, then
    drove into it); an echo that a disc of this sweep now sees past (a passer-by gone) is
    forgotten at once, under every sonar model; a Polaroid disc's silence (maybe a specular
    wall) forgets nothing, only its echoes do."""
    for model in ("cone", "ray", "polaroid"):
        p = Perception(poses, PerceptionConfig())
        g = SafetyGovernor(p, sonar_model=model)
        pose = (0.0, 0.0, 0.0)
        r = [3.0] * 16
        r[3] = r[4] = 0.3  # a surface 0.3 m ahead of the +-10 deg discs
        g.observe(p.features(r).r, pose, 0.1)
        blocked = g.free_arc(pose, 0.3, 0.0)
        assert blocked < 0.3
        for _ in range(20):  # 2 s stopped (cone, ray: silence, seen past at once; polaroid: heard)
            g.observe(p.features([3.0] * 16 if model != "polaroid" else r).r, pose, 0.1)
        if model == "polaroid":  # (the polaroid robot still hears it, then only silence)
            for _ in range(20):
                g.observe(p.features([3.0] * 16).r, pose, 0.1)
            assert g.free_arc(pose, 0.3, 0.0) == blocked, model  # silence clears nothing
            far = [3.0] * 16
            far[3] = far[4] = 1.5  # an echo beyond it: seen through
            g.observe(p.features(far).r, pose, 0.1)
        assert g.free_arc(pose, 0.3, 0.0) == math.inf, model  # seen past: forgotten
    p = Perception(poses, PerceptionConfig())
    g = SafetyGovernor(p, sonar_model="ray")
    r = [3.0] * 16
    r[0] = 0.2  # an echo abeam left, 0.34 m from the centre
    g.observe(p.features(r).r, (0.0, 0.0, 0.0), 0.1)
    for _ in range(30):  # 3 s stopped, turned 20 deg left: the echo falls into the gap
        g.observe(p.features([3.0] * 16).r, (0.0, 0.0, math.radians(20.0)), 0.1)
    assert g.free_arc((0.0, 0.0, math.radians(20.0)), 0.3, 1.0) < 0.5  # still bounds the way


def test_a_standing_robot_does_not_store_the_same_gap_points_again(poses) -> None:  # type: ignore[no-untyped-def]
    """Standing beside a wall seen by the 50 and 90 deg discs, the points drawn through the
    gap between them come out in the same places every sweep: they are stored once, so the
    memory (which free_arc scans every step) stays the size of one sweep's, not 60 sweeps'."""
    p = Perception(poses, PerceptionConfig())
    r = [3.0] * 16
    r[0], r[1] = 0.25, 0.45  # a wall on the left, seen abeam and by the 50 deg disc
    sizes = {}
    for cfg in (GovernorConfig(), GovernorConfig(see_through=False)):
        g = SafetyGovernor(p, cfg)
        for _ in range(60):  # 6 s standing (still_rate: 1.5 s of memory age)
            g.observe(p.features(r).r, (0.0, 0.0, 0.0), 0.1)
        sizes[cfg.see_through] = len(g._px)
        assert g.free_arc((0.0, 0.0, 0.0), 0.3, 1.0) < 0.5  # the wall still bounds a left turn
    assert sizes[True] <= 10 < sizes[False]
