"""The spin calibration of the rotation factor (control/calibration.py), and the corrector
applying it (HeadingFixConfig.rotation_factor)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from control.calibration import CalibrationError, spin_rotation_factor
from control.localization import HeadingCorrector, HeadingFixConfig
from protocol import params_for
from sim_firmware.lab.harness import spin_calibration, true_rotation_factor
from sim_firmware.lab.worldgen import FAMILIES, generate_world

# an L-shaped room with a pillar, as segments (x0, y0, x1, y1), the robot at (0.3, -0.2)
# fmt: off
ROOM = np.array([
    (-2.0, -1.5, 3.0, -1.5), (3.0, -1.5, 3.0, 1.0), (3.0, 1.0, 1.0, 1.0),
    (1.0, 1.0, 1.0, 2.5), (1.0, 2.5, -2.0, 2.5), (-2.0, 2.5, -2.0, -1.5),
    (-1.0, 0.5, -0.6, 0.5), (-0.6, 0.5, -0.6, 0.9),
])
# fmt: on
DISCS = np.radians([90, 50, 30, 10, -10, -30, -50, -90, -90, -130, -150, -170, 170, 150, 130, 90])


def _cast(x: float, y: float, bearing: np.ndarray) -> np.ndarray:
    """Ray distance from (x, y) along each bearing to the nearest ROOM segment (max 5 m)."""
    dx, dy = np.cos(bearing)[:, None], np.sin(bearing)[:, None]
    ax, ay, bx, by = (ROOM[:, k][None, :] for k in range(4))
    ex, ey = bx - ax, by - ay
    den = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((ax - x) * ey - (ay - y) * ex) / den
        u = ((ax - x) * dy - (ay - y) * dx) / den
    t = np.where((np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1), t, np.inf)
    return np.minimum(t.min(axis=1), 5.0)


def _spin(factor: float, turns: float, sign: float = 1.0, noise: float = 0.01) -> tuple:
    """A spin at 3 deg per sweep: true headings, odometry = true x factor, ranges (1 % noise)."""
    rng = np.random.default_rng(7)
    true = sign * np.radians(3.0) * np.arange(int(turns * 120 / factor))
    ranges = np.array([_cast(0.3, -0.2, th + DISCS) for th in true])
    ranges *= 1.0 + noise * rng.standard_normal(ranges.shape)
    return true * factor, ranges


@pytest.mark.parametrize(("factor", "sign"), [(1.03, 1.0), (0.975, -1.0), (1.0, 1.0)])
def test_the_period_with_which_the_ring_repeats_is_the_factor(factor: float, sign: float) -> None:
    """A wheelbase 3 % short reports every turn 3 % long: found to 0.05 %, clockwise too."""
    headings, ranges = _spin(factor, 2.2, sign)
    c = spin_rotation_factor(headings, ranges)
    assert c.factor == pytest.approx(factor, abs=5e-4)
    assert c.turns == pytest.approx(2.2, abs=0.05)
    assert c.contrast > 2.0 and c.residual < 0.05


def test_the_emulated_robot_is_calibrated_to_its_own_wheelbase_error() -> None:
    """Every sonar model, spun at its start in generated worlds (the lab's spin): within 0.4 %
    of the emulator's true factor, which is 2-4 % off."""
    errors, truths = [], []
    for model in ("cone", "ray", "polaroid"):
        for family in FAMILIES[::2]:
            world = generate_world(17002, family=family)
            c = spin_calibration(world, seed=2, noise=True, sonar_model=model)
            true = true_rotation_factor(world, seed=2)
            errors.append(abs(c.factor - true))
            truths.append(abs(true - 1.0))
    assert max(errors) < 0.004
    assert min(truths) > 0.02  # the errors removed were 5-10 times larger


@pytest.mark.parametrize(
    ("headings", "ranges", "message"),
    [
        (np.linspace(0, 6.0, 100), np.ones((100, 16)), "need at least 1.3"),
        (np.r_[np.linspace(0, 9, 50), np.linspace(8.0, 14, 50)], np.ones((100, 16)), "went back"),
        (np.zeros(100), np.ones((100, 16)), "did not turn"),
        (np.linspace(0, 14, 100), np.full((100, 16), 5.0), "no echo"),
        (np.linspace(0, 14, 100), np.ones((99, 16)), "one heading per sweep"),
    ],
)
def test_a_spin_that_cannot_give_a_factor_is_refused(
    headings: np.ndarray, ranges: np.ndarray, message: str
) -> None:
    with pytest.raises(CalibrationError, match=message):
        spin_rotation_factor(headings, ranges)


def test_flat_surroundings_give_no_factor() -> None:
    """Equal ranges at every bearing (a round room) repeat with every period: refused."""
    h = np.radians(3.0) * np.arange(300)
    rng = np.random.default_rng(3)
    with pytest.raises(CalibrationError, match="no clear period"):
        spin_rotation_factor(h, 2.0 + 0.01 * rng.standard_normal((300, 16)))


@pytest.mark.parametrize("calibrated", [True, False])
def test_the_corrector_divides_every_turn_by_the_factor(calibrated: bool) -> None:
    """Odometry reporting 3 % too much rotation over two turns in place: with the factor set
    the corrected heading is the true one; without, 21.6 deg off."""
    cfg = HeadingFixConfig(rotation_factor=1.03 if calibrated else None)
    hc = HeadingCorrector(cfg, params_for("p2dx").sonars)
    true = 0.0
    hc.update((0.0, 0.0, 0.0))  # the start: the frame's origin
    for _ in range(240):
        true += math.radians(3.0)
        hc.update((0.0, 0.0, math.remainder(1.03 * true, 2 * math.pi)))
    err = math.degrees(math.remainder(hc.pose[2] - true, 2 * math.pi))
    assert abs(err) < 1e-6 if calibrated else err == pytest.approx(21.6, abs=0.01)
