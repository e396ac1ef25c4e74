"""Odometry corrections (control/localization.py): wall heading and distance scale."""

from __future__ import annotations

import math
import random
from collections.abc import Sequence

import numpy as np
import pytest

from control.localization import (
    HeadingCorrector,
    HeadingFixConfig,
    SideRun,
    WallFit,
    side_discs,
)
from control.perception import Perception, PerceptionConfig
from protocol import params_for
from sim_firmware.sonar import SonarModel, SonarNoise
from sim_firmware.world import World

from .conftest import Segment, emulator_sonar, walls_world


@pytest.mark.parametrize(("behind", "k"), [(False, 1.03), (True, 0.975)])
def test_distance_scale_from_a_wall_ahead_or_behind(behind: bool, k: float) -> None:
    """Odometry reports k times the true distance. A wall 4.2 m ahead approaches (+-10 deg
    discs), or one 0.6 m behind recedes (+-170 deg discs: the start of most runs), by the
    true distance: either gives the scale, and the path is rescaled about the start."""
    rng = random.Random(1)
    hc = HeadingCorrector()
    x_odom = 0.0
    hc.update((0.0, 0.0, 0.0))
    while x_odom < 4.5:
        x_odom += 0.03
        hc.update((x_odom, 0.0, 0.0))
        r = 0.6 + x_odom / k if behind else 4.2 - x_odom / k
        pair = (r + rng.gauss(0, 0.02), r + rng.gauss(0, 0.02))
        (hc.observe_rear if behind else hc.observe_front)(*pair)
    assert abs(hc.scale - 1 / k) < 0.006
    assert abs(hc.pose[0] - x_odom / k) < 0.03


def test_no_scale_without_a_square_surface() -> None:
    hc = HeadingCorrector()
    for i in range(200):
        hc.update((0.03 * i, 0.0, 0.0))
        hc.observe_front(3.0 - 0.03 * i, 1.0)  # the two discs disagree: oblique surface
    assert hc.scale == 1.0


def _drive_with_drift(hc: HeadingCorrector, drift: float, metres: float, wall: float) -> float:
    """Straight along x at 0.03 m/step; the odometric heading drifts by ``drift`` rad/m, the
    true heading stays 0, and the wall fix sees a wall only for the first ``wall`` metres
    (noise 5 deg, seeded). Returns the corrected heading error at the end (rad)."""
    rng = random.Random(3)
    th_odom = x = 0.0
    hc.update((0.0, 0.0, 0.0))
    while x < metres:
        x += 0.03
        th_odom += drift * 0.03
        hc.update((x, 0.0, th_odom))  # (position increment is tiny next to the heading error)
        if x < wall:
            # the sonars see the TRUE heading relative to the wall (0), plus noise
            hc.observe_wall(rng.gauss(0.0, math.radians(5.0)))
    return abs(hc.pose[2])


def test_heading_drift_is_learned_from_wall_fixes_and_removed_between_walls() -> None:
    """1 deg/m drift: 15 m beside a wall teach the filter part of the drift (the random-walk
    term keeps it cautious); over the next 4 m without walls its heading error stays well
    below the complementary filter's, which lags the drift and then integrates all of it."""
    drift = math.radians(1.0)
    kf = HeadingCorrector()
    err_kf = _drive_with_drift(kf, drift, 19.0, 15.0)
    cf = HeadingCorrector(HeadingFixConfig(drift_cal=False))
    err_cf = _drive_with_drift(cf, drift, 19.0, 15.0)
    assert 0.3 * drift < kf.drift < 1.5 * drift
    assert err_cf > math.radians(3.0)  # 4 m x 1 deg/m, and its lag
    assert err_kf < 0.6 * err_cf


SONARS = params_for("p2dx").sonars


def _corridor(extra: Sequence[Segment] = ()) -> World:
    return walls_world([(-10.0, 0.6, 10.0, 0.6), (-10.0, -0.9, 10.0, -0.9), *extra])


def test_wall_fit_places_echoes_where_a_cone_returns_them() -> None:
    """Noise-free sweeps beside two walls: the fit over the 90/50/130 deg discs gives the
    true angle on both sides, where the lateral pair alone is biased beyond the cone half
    angle (its echo points are put on the disc axes)."""
    sonar = emulator_sonar()
    fit = WallFit(SONARS, HeadingFixConfig())
    per = Perception(SONARS, PerceptionConfig())
    world = _corridor()
    for deg in (-20.0, -10.0, -4.0, 0.0, 3.0, 10.0, 20.0):
        th = math.radians(deg)
        r = sonar.sweep(world, 0.0, 0.0, th).tolist()
        f = per.features(r, None)
        assert f.wall_l and f.wall_r
        for side, phi in ((1, f.phi_l), (-1, f.phi_r)):
            got = fit.fit(r, side, phi)
            assert got is not None
            assert abs(got[0] - th) < math.radians(0.05), (deg, side, got)
            assert got[1] < math.radians(1.5) ** 2
    r = sonar.sweep(world, 0.0, 0.0, math.radians(20.0)).tolist()
    assert abs(per.features(r, None).phi_l - math.radians(20.0)) > math.radians(0.5)


def test_wall_fit_drops_a_disc_that_sees_something_else() -> None:
    """A box face 25 cm off the left wall, in front of the 50 deg disc only: the fit drops
    that echo and keeps the wall's angle (or gives none), never a blend of the two."""
    sonar = emulator_sonar()
    fit = WallFit(SONARS, HeadingFixConfig())
    per = Perception(SONARS, PerceptionConfig())
    world = _corridor([(0.25, 0.35, 0.8, 0.35)])
    for deg in (-5.0, 0.0, 5.0):
        th = math.radians(deg)
        r = sonar.sweep(world, 0.0, 0.0, th).tolist()
        assert r[1] < 0.45  # the 50 deg disc hits the box, not the wall
        got = fit.fit(r, 1, per.features(r, None).phi_l)
        assert got is None or abs(got[0] - th) < math.radians(0.3), (deg, got)


def test_wall_fit_is_tighter_than_the_lateral_pair_under_sonar_noise() -> None:
    """Realistic sonar noise (1 cm + 1 %, dropouts), 400 seeded sweeps within +-10 deg of
    the walls: the fit's rms angle error is under half the lateral pair's (~5 deg)."""
    sonar = emulator_sonar(11)
    fit = WallFit(SONARS, HeadingFixConfig())
    per = Perception(SONARS, PerceptionConfig())
    world = _corridor()
    rng = random.Random(5)
    e_fit: list[float] = []
    e_pair: list[float] = []
    for _ in range(400):
        th = math.radians(rng.uniform(-10.0, 10.0))
        r = sonar.sweep(world, 0.0, rng.uniform(-0.2, 0.0), th).tolist()
        f = per.features(r, None)
        if not f.wall_l:
            continue
        got = fit.fit(r, 1, f.phi_l)
        if got is not None:
            e_fit.append(got[0] - th)
            e_pair.append(f.phi_l - th)
    assert len(e_fit) > 300
    rms_fit, rms_pair = (math.sqrt(sum(v * v for v in e) / len(e)) for e in (e_fit, e_pair))
    assert rms_fit < 0.5 * rms_pair, (rms_fit, rms_pair)


def test_a_fix_far_outside_its_uncertainty_is_ignored() -> None:
    """After metres of consistent 1-deg-accurate fixes, an 8 deg fix (another surface that
    happens to look straight) is gated out; a 1 deg one still moves the heading."""
    hc = HeadingCorrector()
    hc.update((0.0, 0.0, 0.0))
    for i in range(1, 200):
        hc.update((0.03 * i, 0.0, 0.0))
        hc.observe_wall(0.0, math.radians(1.0) ** 2)
    before = hc.pose[2]
    hc.observe_wall(math.radians(8.0), math.radians(1.0) ** 2)
    assert hc.pose[2] == before
    hc.observe_wall(math.radians(1.0), math.radians(1.0) ** 2)
    assert hc.pose[2] != before


def _rotated_l_corridor(angle: float) -> World:
    """An L-shaped corridor 1.6 m wide (8 m along x, then 6 m along y), rotated by ``angle``
    about the start: no wall runs along the start frame's axes."""
    walls = [
        (-1.0, -0.8, 8.8, -0.8),
        (8.8, -0.8, 8.8, 6.0),
        (-1.0, 0.8, 7.2, 0.8),
        (7.2, 0.8, 7.2, 6.0),
        (-1.0, -0.8, -1.0, 0.8),
        (7.2, 6.0, 8.8, 6.0),
    ]
    c, s = math.cos(angle), math.sin(angle)

    def rot(x: float, y: float) -> tuple[float, float]:
        return c * x - s * y, s * x + c * y

    segs = [(*rot(a, b), *rot(x, y)) for a, b, x, y in walls]
    return World(segments=np.array(segs), start=(0.0, 0.0, angle), goal=rot(8.0, 5.0))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_off_axis_start_in_a_rotated_building_is_never_worse_than_odometry(seed: int) -> None:
    """The building is rotated 33 deg and the robot starts 70 deg off the corridor: nothing
    about the start heading is assumed. At the end the estimate is within the goal
    tolerance of the truth, no further off than raw odometry, and its heading likewise."""
    from control.navigator import FusedNavigator
    from control.outcome import judge_arrival
    from sim_firmware.robot import SimRobot

    w = _rotated_l_corridor(math.radians(33.0))
    x, y, th = w.start
    w = World(segments=w.segments, start=(x, y, th + math.radians(70.0)), goal=w.goal)
    sim = SimRobot(w, params_for("p2dx"), seed=seed, noise=True)
    nav = FusedNavigator(sonar_poses=SONARS)
    assert w.goal is not None
    for _ in range(1200):
        ranges = [float(r) for r in sim.sonar_ranges()]
        u, v, d = nav.step(ranges, tuple(float(a) for a in sim.odom_pose), w.goal, 0.1)  # type: ignore[arg-type]
        dist = math.hypot(w.goal[0] - d.pose[0], w.goal[1] - d.pose[1])
        if judge_arrival(dist, d.pose_cov, 0.25) is not None:
            break
        sim.command(u, v)
        sim.step(0.1)
    t, o, e = sim.true_pose, sim.odom_pose, d.pose
    est_err = math.hypot(e[0] - t[0], e[1] - t[1])
    odo_err = math.hypot(o[0] - t[0], o[1] - t[1])
    assert math.hypot(t[0] - w.goal[0], t[1] - w.goal[1]) <= 0.25
    assert est_err <= odo_err + 0.02, (est_err, odo_err)
    assert abs(math.remainder(e[2] - t[2], math.tau)) <= abs(
        math.remainder(o[2] - t[2], math.tau)
    ) + math.radians(0.5)
    assert nav.localizer.dirs and any(dd.established for dd in nav.localizer.dirs)


@pytest.mark.parametrize(("creep", "learned"), [(0.0, True), (0.25, False)])
def test_a_direction_is_learned_from_one_straight_wall_not_a_corner_chord(
    creep: float, learned: bool
) -> None:
    """1.2 m along a wall whose fits agree on the angle (1 deg, parallel). On a straight
    wall the fitted line keeps its offset and the direction becomes a reference; across
    the two walls of an obtuse corner the chord's angle holds but its offset creeps with
    the robot (here 0.25 m per metre), so no reference is set from it."""
    hc = HeadingCorrector()
    hc.update((0.0, 0.0, 0.0))
    for i in range(1, 40):
        x = 0.03 * i
        hc.update((x, 0.0, 0.0))
        hc.observe_wall(0.0, math.radians(1.0) ** 2, (0.0, 1.0 + creep * x))
    assert [d.established for d in hc.dirs] == [learned]


def test_the_guard_refuses_a_fix_odometry_calls_implausible() -> None:
    """A reference is learned from consistent fixes near the start; after 2 m straight (odometry
    heading sd about 1.3 deg) a wall 11 deg off the reference is not a fix but evidence for
    another direction, and a 5 deg one measured at 3 deg sd (inside the 2-sigma association
    window) would turn the heading 5 deg from odometry's: the guard refuses it."""
    hc = HeadingCorrector()
    hc.update((0.0, 0.0, 0.0))
    for i in range(1, 40):
        hc.update((0.03 * i, 0.0, 0.0))
        hc.observe_wall(0.0, math.radians(0.5) ** 2)
    assert [d.established for d in hc.dirs] == [True]
    for i in range(40, 70):
        hc.update((0.03 * i, 0.0, 0.0))
    before = hc.pose[2]
    hc.observe_wall(math.radians(11.0), math.radians(0.5) ** 2)  # within snap_tol of the ref
    assert hc.pose[2] == before and hc.rejected == 0
    assert [d.established for d in hc.dirs] == [True, False]  # a candidate of its own
    hc.observe_wall(math.radians(5.0), math.radians(3.0) ** 2)
    assert hc.pose[2] == before
    assert hc.rejected == 1


def test_an_odometry_jump_is_a_new_frame_not_motion() -> None:
    hc = HeadingCorrector()
    hc.update((0.0, 0.0, 0.0))
    hc.update((0.05, 0.0, 0.0))
    assert hc.travel == pytest.approx(0.05)
    hc.update((30.0, 4.0, 1.0))  # the robot was power-cycled or replaced
    assert hc.travel == 0.0
    assert hc.pose == (30.0, 4.0, 1.0)


def _after_a_half_turn() -> tuple[HeadingCorrector, float]:
    """A corrector that has turned half a turn in place: (it, the odometric heading)."""
    hc = HeadingCorrector()
    hc.update((0.0, 0.0, 0.0))
    th = 0.0
    while th < math.pi:
        th += 0.05
        hc.update((0.0, 0.0, th))
    return hc, th


def _along_a_wall(hc: HeadingCorrector, th: float, steps: int) -> None:
    """Straight on at heading th, 3 cm a step, a 1 deg wall fix at each (seeded)."""
    rng = random.Random(5)
    for i in range(1, steps):
        hc.update((-0.03 * i, 0.0, th))
        hc.observe_wall(rng.gauss(0.0, math.radians(1.0)), math.radians(1.0) ** 2, (0.0, 1.0))


def test_a_reference_set_after_a_turn_bounds_the_covariance_not_each_fix() -> None:
    """A half turn in place first (2.5 % wheelbase prior: heading sd about 4.5 deg), then a
    reference is learned along a wall. That inherited error is common to every fix against the
    reference: it stays in the pose covariance, but the fixes, 1 deg each, soon agree to well
    under it, so one 2 deg fix moves the heading a little (not by half), and a wall 9 deg off
    (a neighbouring building direction) is not taken for a fix."""
    hc, th = _after_a_half_turn()
    inherited = hc.covariance[2][2]
    assert math.radians(4.0) < math.sqrt(inherited) < math.radians(5.0)
    _along_a_wall(hc, th, 60)
    assert [d.established for d in hc.dirs] == [True]
    assert hc.covariance[2][2] >= 0.99 * inherited  # the start-frame heading is no surer
    before = hc.pose[2]
    hc.observe_wall(math.radians(2.0), math.radians(1.0) ** 2, (0.0, 1.0))
    assert 0.0 < abs(math.remainder(hc.pose[2] - before, 2 * math.pi)) < math.radians(0.5)
    before = hc.pose[2]
    hc.observe_wall(math.radians(9.0), math.radians(1.0) ** 2, (0.0, 1.0))
    assert hc.pose[2] == before and len(hc.dirs) == 2


def test_a_first_reference_seen_across_a_turn_keeps_the_turns_wheelbase_error() -> None:
    """Two fits of a wall at the start, a half turn in place, then the wall seen from the
    other side: much of the reference is the later fits, taken in a frame the wheelbase error
    (2.5 % prior) may have turned by 4.5 deg, so it is uncertain by the mean turn of its
    weighted fits (here 1.3 deg), not by the heading variance of its first fit (0.1 deg;
    realistic suites: first references 2.2 deg rms off, claiming 0.24 deg)."""
    hc = HeadingCorrector()
    hc.update((0.0, 0.0, 0.0))
    for i in (1, 2):
        hc.update((0.03 * i, 0.0, 0.0))
        hc.observe_wall(0.0, math.radians(1.0) ** 2, (0.0, 1.0))
    th = 0.0
    while th < math.pi:
        th += 0.05
        hc.update((0.06, 0.0, th))
    _along_a_wall(hc, th, 60)
    (ref,) = [d for d in hc.dirs if d.established]
    sd = math.sqrt(ref.shared)
    assert math.radians(1.0) < sd < math.radians(4.5)
    assert math.sqrt(hc.covariance[2][2]) >= 0.99 * sd  # the pose covariance keeps it


def test_a_few_fits_off_by_several_sd_do_not_set_the_reference() -> None:
    """Along one wall, the first three fits run 3.8 deg off (as near the corner at a
    corridor's closed end), the rest within 0.2 deg, each claiming 1 deg: inside the 4 deg
    window of the mean, but more than 3 sd off it, so they are dropped and the reference is
    the wall's (with them it was 0.68 deg off)."""
    hc = HeadingCorrector()
    hc.update((0.0, 0.0, 0.0))
    i = 0
    while not any(d.established for d in hc.dirs) and i < 200:
        i += 1
        hc.update((0.03 * i, 0.0, 0.0))
        z = 3.8 if i <= 3 else (0.2 if i % 2 else -0.2)
        hc.observe_wall(math.radians(-z), math.radians(1.0) ** 2, (0.0, 1.0))
    (ref,) = [d for d in hc.dirs if d.established]
    assert abs(ref.beta) < math.radians(0.1)


@pytest.mark.parametrize("model", ["cone", "ray", "polaroid"])
def test_a_side_disc_run_gives_the_wall_angle_on_every_sonar_model(model: str) -> None:
    """Driving 1.25 m between two straight walls, weaving +-3 deg about a heading 4 deg
    towards the left one (realistic noise of each model, 10 seeds): the four 90 deg discs'
    ranges against the travel (``SideRun``, the turns taken out) give the angle to the wall
    unbiased, rms under 1 deg on every model, with an honest sd (a single sweep's fit on
    polaroid: ~5 deg)."""
    p = params_for("p3dx-sh")
    world = walls_world([(-5.0, 0.8, 10.0, 0.8), (-5.0, -0.9, 10.0, -0.9)])
    cfg = HeadingFixConfig()
    discs = side_discs(p.sonars)
    errs: list[float] = []
    sds: list[float] = []
    for seed in range(10):
        sonar = SonarModel(p, SonarNoise.realistic(model), np.random.default_rng(seed), model=model)
        runs = [SideRun(cfg, side, x) for _, side, x, _ in discs]
        x = y = s = 0.0
        th = math.radians(4.0)
        while s < 1.25:
            x, y, s = x + 0.03 * math.cos(th), y + 0.03 * math.sin(th), s + 0.03
            th_prev, th = th, math.radians(4.0 + 3.0 * math.sin(2.0 * math.pi * s / 1.2 + seed))
            r = sonar.sweep(world, x, y, th)
            for (i, _, _, _), run in zip(discs, runs, strict=True):
                if (got := run.add(0.03, th - th_prev, float(r[i]))) is not None:
                    errs.append(got[0] - th)
                    sds.append(math.sqrt(got[1]))
    assert len(errs) >= 30  # most windows give an angle
    mean = sum(errs) / len(errs)
    rms = math.sqrt(sum(e * e for e in errs) / len(errs))
    assert abs(mean) < math.radians(0.3), math.degrees(mean)
    assert rms < math.radians(1.0), math.degrees(rms)
    assert rms < 1.5 * sorted(sds)[len(sds) // 2]  # the claimed sd is honest


def test_the_claim_keeps_the_holding_reference_error_however_many_fixes() -> None:
    """Fixes against a reference say nothing about that reference's own error (here the 4-5
    deg the heading had when the reference was learned after a half turn), and that error
    turns the whole path about the start. However many fixes follow, the position's spread
    across the displacement stays at least the reference's sd times the distance from the
    start (docs/localization.md, "Covariance")."""
    hc, th = _after_a_half_turn()
    _along_a_wall(hc, th, 400)  # 12 m
    (ref,) = [d for d in hc.dirs if d.established]
    dx = hc.pose[0] - hc.start[0]
    assert abs(dx) > 11.0 and math.sqrt(ref.var) > math.radians(4.0)
    across = math.sqrt(hc.covariance[1][1])  # displacement along x: the spread along y
    assert across >= 0.99 * math.sqrt(ref.var) * abs(dx)


def _fits_every_way(hc: HeadingCorrector, along: float, steps: int, seed: int) -> None:
    """Straight on along x, 3 cm a step, a 1 deg wall fit at each: a share ``along`` of them
    on the building's direction (0 deg), the rest at random angles (an obstacle field's
    faces), each on a line of its own."""
    rng = random.Random(seed)
    for i in range(1, steps):
        x = 0.03 * i
        hc.update((x, 0.0, 0.0))
        on = rng.random() < along
        phi = rng.gauss(0.0, math.radians(1.0)) if on else rng.uniform(-0.7, 0.7)
        foot = (0.0, 1.0) if on else (0.0, rng.uniform(0.3, 2.0))
        hc.observe_wall(phi, math.radians(1.0) ** 2, foot)


@pytest.mark.parametrize(("along", "learned"), [(0.35, False), (0.8, True)])
def test_a_reference_needs_the_fits_to_run_mostly_one_way(along: float, learned: bool) -> None:
    """3 m of fits, a share of them on one straight wall: with 35 % along it (the others
    every way, as among an obstacle field's faces) the wall's direction is no building's, and
    no reference is set; with 80 % it is. Without the building evidence (dir_share off) the
    35 % wall sets one too (docs/localization.md, "Clutter")."""
    hc = HeadingCorrector()
    hc.update((0.0, 0.0, 0.0))
    _fits_every_way(hc, along, 100, seed=3)
    assert any(d.established for d in hc.dirs) is learned
    off = HeadingCorrector(HeadingFixConfig(building_evidence=False))
    off.update((0.0, 0.0, 0.0))
    _fits_every_way(off, along, 100, seed=3)
    assert any(d.established for d in off.dirs)


def test_fixes_pause_while_the_fits_scatter_and_resume_along_walls() -> None:
    """A reference from a wall; then 2 m where three fits in four point every way and the
    rest lie 2 deg off the reference (a box face near the building's direction): the running
    share of fits along a reference falls under fix_share and the heading holds. Back along
    a wall the share recovers and the fixes resume."""
    hc = HeadingCorrector()
    hc.update((0.0, 0.0, 0.0))
    _along_a_wall(hc, 0.0, 40)  # (heading 0, moving backwards: the helper's convention)
    assert [d.established for d in hc.dirs] == [True]
    assert hc.share > 0.8
    rng = random.Random(7)
    paused = moved = 0  # 2 deg fits while the share is under fix_share; those that moved it
    for i in range(40, 110):
        hc.update((-0.03 * i, 0.0, 0.0))
        phi = math.radians(2.0) if i % 4 == 0 else rng.uniform(0.3, 0.7) * rng.choice((-1, 1))
        th0, low = hc.pose[2], hc.share < 0.7  # (cone's fix_share)
        hc.observe_wall(phi, math.radians(1.0) ** 2, (0.0, 1.0))
        if low and i % 4 == 0:
            paused += 1
            moved += hc.pose[2] != th0
    assert hc.share < 0.5 and paused >= 10 and moved == 0
    st = hc.state  # what the daemon's <p>/nav reports (localization)
    assert st.paused and st.references == 1 and st.share == hc.share
    for i in range(110, 200):
        hc.update((-0.03 * i, 0.0, 0.0))
        hc.observe_wall(math.radians(2.0), math.radians(1.0) ** 2, (0.0, 1.0))
    assert hc.share > 0.7 and not hc.state.paused
    assert abs(hc.pose[2]) > math.radians(0.5)  # the 2 deg walls moved it again


@pytest.mark.parametrize(("seed", "model"), [(5, "cone"), (49, "cone"), (21, "ray")])
def test_in_an_obstacle_field_the_estimate_is_no_worse_than_odometry(seed: int, model: str) -> None:
    """Clutter halls of the suites (lab.worldgen ``clutter``, development seeds), realistic
    odometry: without the building evidence the corrections, pulled by box faces near the
    hall's direction, ended these runs 1.1-2.6 m off where odometry was 0.05-1.3 m off; now
    the estimate ends no further off than odometry, in position and heading. (On ``polaroid``
    the shares are lower and the estimate's p90 stays 10 % over odometry's: docs/localization.md,
    "Clutter".)"""
    from bench.table1 import ODOMETRY, navigators
    from sim_firmware.lab.harness import run_episode
    from sim_firmware.lab.worldgen import generate_world

    world = generate_world(17000 + seed, family="clutter")
    nav = navigators(model)["fused"](world)
    ep = run_episode(
        world, nav, seed=seed, noise=True, sonar_model=model, odometry=ODOMETRY["realistic"]
    )
    est, odo = ep.estimate_error, ep.odometry_error
    assert est is not None and odo is not None
    assert est.position <= odo.position + 0.05, (est, odo)
    assert est.heading <= odo.heading + math.radians(0.5), (est, odo)


def test_a_calibrated_robots_drift_and_wheel_scale_leave_its_odometry() -> None:
    """``drift_rate`` and ``distance_factor`` (a robot's learned odometry errors) come out
    of every increment: 10 m straight on, reported 2 % long with 0.5 deg/m of heading drift
    (the emulator's model, sim_firmware/odometry.py), ends 10 m straight on."""
    drift, k = math.radians(0.5), 1.02
    cal = HeadingCorrector(HeadingFixConfig(drift_rate=drift, distance_factor=k))
    raw = HeadingCorrector()
    x = y = th = 0.0
    cal.update((x, y, th))
    raw.update((x, y, th))
    for _ in range(200):  # 5 cm true steps, the odometry's report of them
        ds, dth = 0.05 * k, drift * 0.05
        x, y = x + ds * math.cos(th + 0.5 * dth), y + ds * math.sin(th + 0.5 * dth)
        th += dth
        end = cal.update((x, y, th))
        raw.update((x, y, th))
    # (to the increments' half-step frame: 2 mm across over 10 m)
    assert end[0] == pytest.approx(10.0, abs=1e-4) and abs(end[1]) < 3e-3 and abs(end[2]) < 1e-6
    assert raw.pose[1] > 0.4  # uncalibrated: the drift's arc
    # the filter's priors are the residuals' now: the drift's and the scale's sds
    assert cal.learned().drift_sigma == pytest.approx(math.radians(0.05))
    assert cal.learned().distance_factor == pytest.approx(k)
