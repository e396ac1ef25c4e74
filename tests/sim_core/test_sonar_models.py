"""The three sonar models (cone, ray, polaroid) on hand-made geometry, seeding, the beam module.

Geometry is built in the frame of disc 3 (heading 10 deg) of a P3-DX at the origin facing +x:
x along the disc axis, y to its left, origin at the transducer.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from numpy.typing import NDArray

from control.sonar_beam import MODELS, POLAROID_HALF_ANGLE, BeamNoise, beam_model
from protocol import params_for
from sim_firmware.robot import SimRobot
from sim_firmware.sonar import SonarModel, real_vertices
from sim_firmware.world import World, load_world

PARAMS = params_for("p3dx-sh")
DISC = 3
MAX = PARAMS.sonar_max_range
POLAROID = beam_model("polaroid")


def disc_world(*segments: tuple[float, float, float, float]) -> World:
    """Segments given in the disc frame, placed in the world for the robot at (0, 0, 0)."""
    s = PARAMS.sonars[DISC]
    c, n = math.cos(s.heading), math.sin(s.heading)
    rows = []
    for x1, y1, x2, y2 in segments:
        rows.append(
            [
                s.x + c * x1 - n * y1,
                s.y + n * x1 + c * y1,
                s.x + c * x2 - n * y2,
                s.y + n * x2 + c * y2,
            ]
        )
    return World(np.array(rows))


def reading(world: World, model: str, noise: BeamNoise | None = None, seed: int = 0) -> float:
    rng = np.random.default_rng(seed) if noise is not None else None
    return float(SonarModel(PARAMS, noise, rng, model=model).sweep(world, 0.0, 0.0, 0.0)[DISC])


def wall(normal_deg: float, distance: float, half_length: float = 10.0) -> World:
    """A straight wall whose normal is `normal_deg` off the disc axis, `distance` away."""
    a = math.radians(normal_deg)
    nx, ny = math.cos(a), math.sin(a)
    fx, fy = distance * nx, distance * ny
    tx, ty = -ny * half_length, nx * half_length
    return disc_world((fx - tx, fy - ty, fx + tx, fy + ty))


# Wall at 60 deg incidence to the disc axis, 1 m perpendicular distance from the transducer.
OBLIQUE = wall(-60.0, 1.0)


def test_oblique_wall_60_deg_per_model() -> None:
    # cone: the ray nearest the normal is at the cone edge, 52.5 deg incidence.
    assert reading(OBLIQUE, "cone") == pytest.approx(1.0 / math.cos(math.radians(52.5)))
    assert reading(OBLIQUE, "ray") == pytest.approx(1.0 / math.cos(math.radians(60.0)))  # 2 m
    # polaroid: every lobe ray is >= 47 deg off the normal, far past 15 deg: no echo.
    assert reading(OBLIQUE, "polaroid") == MAX


def test_oblique_wall_polaroid_with_noise_is_never_the_wall() -> None:
    noise = BeamNoise.realistic("polaroid")
    model = SonarModel(PARAMS, noise, np.random.default_rng(3), model="polaroid")
    r = np.array([model.sweep(OBLIQUE, 0.0, 0.0, 0.0)[DISC] for _ in range(200)])
    # No second surface here, so multipath finds nothing either: always max range.
    np.testing.assert_array_equal(r, np.full(200, MAX))


@pytest.mark.parametrize("model", MODELS)
def test_normal_incidence_gives_perpendicular_distance(model: str) -> None:
    assert reading(wall(0.0, 1.2), model) == pytest.approx(1.2, abs=1e-12)


# A 12 cm wide post 1.5 m ahead, spanning 3.3-7.9 deg left of the disc axis.
POST = disc_world(
    (1.5, 0.087, 1.5, 0.207),
    (1.5, 0.207, 1.62, 0.207),
    (1.62, 0.207, 1.62, 0.087),
    (1.62, 0.087, 1.5, 0.087),
)


def test_narrow_object_off_axis_seen_by_lobes_missed_by_ray() -> None:
    assert reading(POST, "cone") == pytest.approx(1.5 / math.cos(math.radians(3.75)))
    polaroid_ray = POLAROID.offsets[6]  # 6.44 deg, the only lobe ray on the post
    assert math.degrees(polaroid_ray) == pytest.approx(6.44, abs=0.01)
    assert reading(POST, "polaroid") == pytest.approx(1.5 / math.cos(polaroid_ray))
    assert reading(POST, "ray") == MAX


# A concave corner at V = (2, 0.2) (5.7 deg off axis) whose walls run back at +-20 deg to the
# axis: every lobe ray meets a wall at 65-80 deg incidence.
V = (2.0, 0.2)
_A = math.radians(20.0)
CORNER = disc_world(
    (V[0], V[1], V[0] - 3 * math.cos(_A), V[1] + 3 * math.sin(_A)),
    (V[0], V[1], V[0] - 3 * math.cos(_A), V[1] - 3 * math.sin(_A)),
)


def test_polaroid_corner_reflector_echoes_near_the_vertex() -> None:
    r = reading(CORNER, "polaroid")
    assert r == pytest.approx(math.hypot(*V), abs=0.1)  # the corner, not a wall
    # Without the vertex rule both walls are specular: no echo at all.
    no_vertex = replace(POLAROID, vertex_radius=0.0)
    assert SonarModel(PARAMS, model=no_vertex).sweep(CORNER, 0.0, 0.0, 0.0)[DISC] == MAX
    # The centre ray alone hits the lower wall 1.45 m out, well short of the corner.
    assert reading(CORNER, "ray") == pytest.approx(V[0] - V[1] / math.tan(_A))


def test_straight_joint_in_a_wall_is_no_corner() -> None:
    # OBLIQUE drawn in two pieces meeting where the centre ray hits it (2, 0): still specular.
    a = math.radians(-60.0)
    n = np.array([math.cos(a), math.sin(a)])
    t = np.array([-n[1], n[0]])
    j = np.array([2.0, 0.0])  # on the wall: j . n = 1
    split = disc_world((*(j - 10 * t), *j), (*j, *(j + 10 * t)))
    assert reading(split, "polaroid") == MAX
    flags = real_vertices(split.segments)
    np.testing.assert_array_equal(flags, [[True, False], [False, True]])  # free ends are edges
    np.testing.assert_array_equal(real_vertices(CORNER.segments), [[True, True], [True, True]])


def _second_wall() -> tuple[World, float]:
    """OBLIQUE plus a short wall square to the centre ray's mirror image, 1.2 m past the bounce.

    The centre ray hits OBLIQUE at (2, 0) and reflects at +60 deg; path 2 + 1.2 = 3.2 m."""
    h = np.array([2.0, 0.0])
    r = np.array([0.5, math.sqrt(3.0) / 2.0])
    p = np.array([-r[1], r[0]])
    c = h + 1.2 * r
    a, b = c - 0.3 * p, c + 0.3 * p
    far = wall(-60.0, 1.0).segments  # already in world coordinates
    near = disc_world((a[0], a[1], b[0], b[1])).segments
    return World(np.r_[far, near]), 3.2


def test_polaroid_multipath_is_the_path_via_a_second_reflection() -> None:
    world, path = _second_wall()
    assert reading(world, "polaroid") == MAX  # noise off: no multipath, no echo
    always = BeamNoise(multipath=1.0)  # every specular loss takes its multipath echo
    assert reading(world, "polaroid", always) == pytest.approx(path, abs=1e-9)
    noise = BeamNoise.realistic("polaroid")
    model = SonarModel(PARAMS, noise, np.random.default_rng(11), model="polaroid")
    r = np.array([model.sweep(world, 0.0, 0.0, 0.0)[DISC] for _ in range(600)])
    ghost = np.abs(r - path) < 5 * float(model.beam.range_sigma(path))
    assert np.all(ghost | (r == MAX))  # never the 2 m wall distance
    # P(multipath) x P(no dropout) = 0.5 x 0.98
    assert ghost.mean() == pytest.approx(noise.multipath * (1 - noise.dropout), abs=0.06)


@pytest.mark.parametrize("model", MODELS)
def test_seeded_same_seed_same_readings_other_seed_other_noise(model: str) -> None:
    office = load_world("office")
    noise = BeamNoise.realistic(model)

    def run(seed: int) -> NDArray[np.float64]:
        m = SonarModel(PARAMS, noise, np.random.default_rng(seed), model=model)
        return np.array([m.sweep(office, 0.3 * k, 0.0, 0.1 * k) for k in range(40)])

    a, b, c = run(5), run(5), run(6)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    exact = np.array(
        [SonarModel(PARAMS, model=model).sweep(office, 0.3 * k, 0.0, 0.1 * k) for k in range(40)]
    )
    assert not np.array_equal(a, exact)  # the noise does something
    assert a.min() >= 0.0 and a.max() <= MAX


def test_ray_noise_is_mobilesim_uniform_half_millimetre() -> None:
    office = load_world("office")
    m = SonarModel(PARAMS, BeamNoise.realistic("ray"), np.random.default_rng(1), model="ray")
    exact = SonarModel(PARAMS, model="ray").sweep(office, 0.0, 0.0, 0.0)
    err = np.array([m.sweep(office, 0.0, 0.0, 0.0) for _ in range(300)]) - exact
    echo = exact < MAX
    assert np.abs(err[:, echo]).max() <= 0.0005
    assert np.abs(err[:, echo]).max() > 0.0004
    assert np.all(err[:, ~echo] == 0.0)


def test_simrobot_sonar_model_keyword() -> None:
    office = load_world("office")
    assert SimRobot(office, PARAMS).sonar.model == "cone"
    for model in MODELS:
        robot = SimRobot(office, PARAMS, seed=2, noise=True, sonar_model=model)
        assert robot.sonar.model == model
        assert robot.sonar.noise == BeamNoise.realistic(model)
        assert robot.sonar_ranges().shape == (16,)
    with pytest.raises(ValueError, match="unknown sonar model 'sonic'"):
        SimRobot(office, PARAMS, sonar_model="sonic")
    with pytest.raises(ValueError, match="exactly one ray"):
        SimRobot(office, PARAMS, sonar_model="ray", rays_per_cone=5)
    assert SimRobot(office, PARAMS, sonar_model="polaroid", rays_per_cone=5).sonar.rays == 5


def test_beam_model_descriptions() -> None:
    assert math.degrees(POLAROID_HALF_ANGLE) == pytest.approx(12.9, abs=0.05)
    assert POLAROID.rays == 9 and POLAROID.offsets[4] == 0.0
    assert POLAROID.offsets[-1] == pytest.approx(POLAROID.half_angle)
    assert POLAROID.critical_angle == pytest.approx(math.radians(15.0))
    ray = beam_model("ray")
    assert ray.rays == 1 and ray.half_angle == 0.0 and ray.critical_angle is None
    cone = beam_model("cone")
    np.testing.assert_allclose(np.degrees(cone.offsets), [-7.5, -3.75, 0.0, 3.75, 7.5])
    assert cone.cos_critical() is None
    assert cone.cos_critical(cone.noise) == pytest.approx(math.cos(math.radians(70.0)))
    assert float(POLAROID.range_sigma(2.0)) == pytest.approx(0.03)
    with pytest.raises(ValueError, match="one ray"):
        beam_model("ray", rays=3)


def test_reading_rules_on_plain_arrays() -> None:
    """The beam module alone, as mapping / localisation would call it: (n, k) per-ray input."""
    dist = np.array([[1.0, 0.8, 1.2] + [np.inf] * 6, [2.0] * 9])
    cos_inc = np.array([[0.99, 0.5, 0.99] + [1.0] * 6, [0.5] * 9])
    vertex = np.zeros_like(dist, dtype=bool)
    r = POLAROID.reading(dist, cos_inc, max_range=MAX, vertex=vertex)
    np.testing.assert_array_equal(r, [1.0, MAX])  # 0.8 is specular (60 deg): the 1.0 echo wins
    vertex[1, 3] = True
    r = POLAROID.reading(dist, cos_inc, max_range=MAX, vertex=vertex)
    np.testing.assert_array_equal(r, [1.0, 2.0])  # a corner always echoes
    with pytest.raises(ValueError, match="rng"):
        POLAROID.reading(dist, cos_inc, max_range=MAX, noise=POLAROID.noise)
    # Multipath callback: asked only for readings lost to specular reflection.
    asked: list[NDArray[np.bool_]] = []

    def multipath(mask: NDArray[np.bool_]) -> NDArray[np.float64]:
        asked.append(mask.copy())
        return np.where(mask, 4.0, np.inf)

    r = POLAROID.reading(
        dist,
        cos_inc,
        max_range=MAX,
        noise=BeamNoise(multipath=1.0),
        rng=np.random.default_rng(0),
        multipath=multipath,
    )
    np.testing.assert_array_equal(r, [1.0, 4.0])
    np.testing.assert_array_equal(asked[0], [False, True])
