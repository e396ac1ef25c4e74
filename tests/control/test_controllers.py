"""Closed-loop convergence and Lyapunov decrease of each controller in its own setting."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from control.controllers import (
    CorridorController,
    CorridorGains,
    GoalGains,
    GoalSeeker,
    ImpedanceAvoider,
    WallFollower,
    corridor_energy,
    corridor_law,
    goal_polar,
    wrap,
)
from control.perception import Perception, PerceptionConfig

from .conftest import corridor_ranges

G = CorridorGains()


def test_eq5_closed_form_matches_quadrature() -> None:
    for xt in (-0.8, -0.1, 0.0, 0.3, 1.5):
        eta = np.linspace(0.0, abs(xt), 20001)
        k2 = G.k2 / (G.a2 + eta)
        integral = float(np.sum(0.5 * (k2[1:] * eta[1:] + k2[:-1] * eta[:-1]) * np.diff(eta)))
        assert corridor_energy(0.2, xt, G) == pytest.approx(0.02 + integral, abs=1e-8)


@pytest.mark.parametrize("x0,phi0", [(0.4, 0.5), (-0.5, 0.0), (0.0, -0.8), (0.3, -0.6)])
def test_corridor_reduced_kinematics_converges(x0: float, phi0: float) -> None:
    """Eq. 2 with eq. 3: x~ and phi -> 0, V (eq. 5) non-increasing (eq. 6), |w| <= k1 + k2 u."""
    xt, phi, dt = x0, phi0, 0.01
    v_prev = corridor_energy(phi, xt, G)
    for _ in range(4000):  # 40 s
        w, v = corridor_law(phi, xt, G)
        assert abs(w) <= G.k1 + G.k2 * G.u + 1e-12
        assert v <= v_prev + 1e-9
        v_prev = v
        # RK2 on eq. 2
        xm, pm = xt + 0.5 * dt * G.u * math.sin(phi), phi + 0.5 * dt * w
        wm, _ = corridor_law(pm, xm, G)
        xt, phi = xt + dt * G.u * math.sin(pm), phi + dt * wm
    assert abs(xt) < 0.01 and abs(phi) < 0.01


def _unicycle(x: float, y: float, th: float, u: float, w: float, dt: float):  # type: ignore[no-untyped-def]
    return x + u * math.cos(th) * dt, y + u * math.sin(th) * dt, th + w * dt


def test_corridor_controller_through_sonar_geometry(poses) -> None:  # type: ignore[no-untyped-def]
    """Full loop: exact corridor ranges -> perception -> CN -> unicycle eq. 1."""
    per = Perception(poses, PerceptionConfig())
    cn = CorridorController()
    x, y, th = 0.0, 0.35, -0.3
    energies = []
    for _ in range(300):
        f = per.features(corridor_ranges(poses, y, th))
        o = cn.compute(f, (x, y, th), (0.0, 0.0), 0.1)
        energies.append(o.energy)
        x, y, th = _unicycle(x, y, th, o.u, o.w, 0.1)
    assert abs(y) < 0.03 and abs(th) < 0.03
    assert energies[-1] < 0.01 * energies[0]
    assert all(b <= a + 1e-3 for a, b in itertools.pairwise(energies))


@pytest.mark.parametrize("side", ["L", "R"])
def test_wall_follower_converges_to_d_wall(poses, side: str) -> None:  # type: ignore[no-untyped-def]
    """Only one wall visible (the other one far): WF keeps d_wall = 0.5 m from it."""
    per = Perception(poses, PerceptionConfig())
    wf = WallFollower(side, d_wall=0.5)
    sgn = 1.0 if side == "L" else -1.0
    x, y, th = 0.0, 0.0, 0.2 * sgn
    energies = []
    for _ in range(400):
        # one wall at y = sgn*1.0 (the other side at 4.0 -> out of range)
        r = corridor_ranges(poses, y + sgn * 1.5, th, half=2.5)
        f = per.features(r)
        o = wf.compute(f, (x, y, th), (0.0, 0.0), 0.1)
        energies.append(o.energy)
        x, y, th = _unicycle(x, y, th, o.u, o.w, 0.1)
    assert abs(abs(sgn * 1.0 - y) - 0.5) < 0.02 and abs(th) < 0.03
    assert energies[-1] < 0.01 * energies[0]


@pytest.mark.parametrize("start", [(0.0, 0.0, 0.0), (2.0, -1.0, 3.0), (-3.0, 2.0, -1.0)])
def test_goal_seeker_converges_energy_decreases(start: tuple[float, float, float]) -> None:
    gs = GoalSeeker(GoalGains(w_max=10.0))  # unsaturated: alpha' = -alpha exactly
    goal = (1.0, 1.0)
    x, y, th = start
    dt = 0.01
    v_prev = math.inf
    a0 = goal_polar((x, y, th), goal)[1]
    for k in range(3000):
        o = gs.compute(None, (x, y, th), goal, dt)
        assert o.u <= 0.3 + 1e-12
        if goal_polar((x, y, th), goal)[0] > 1e-3:  # eq. 7; at the goal alpha is undefined
            assert o.energy <= v_prev + 1e-9
        v_prev = o.energy
        if k == 100:  # t = 1 s: alpha = alpha0 e^-1
            assert goal_polar((x, y, th), goal)[1] == pytest.approx(a0 * math.exp(-1.0), abs=0.02)
        x, y, th = _unicycle(x, y, wrap(th), o.u, o.w, dt)
    assert math.hypot(x - goal[0], y - goal[1]) < 0.1


def test_goal_seeker_bounded() -> None:
    gs = GoalSeeker()
    for th in np.linspace(-3.1, 3.1, 25):
        o = gs.compute(None, (0.0, 0.0, float(th)), (5.0, 5.5), 0.1)
        assert 0.0 <= o.u <= 0.3 and abs(o.w) <= 1.0


def test_impedance_avoider_turns_away_from_wall(poses) -> None:  # type: ignore[no-untyped-def]
    """Wall 1.2 m ahead, approached at 30 deg: OA turns parallel without touching it and its
    energy (eq. 8) decays after the encounter peak."""
    per = Perception(poses, PerceptionConfig())
    oa = ImpedanceAvoider(per)
    # wall y = 1.2; robot heading 60 deg towards it (30 deg incidence)
    x, y, th = 0.0, 0.0, math.radians(60)
    energies, clear = [], []
    for _ in range(200):
        r = corridor_ranges(poses, y - 1.2 + 10.0, th, half=10.0)  # only the y=1.2 wall
        f = per.features(r)
        o = oa.compute(f, (x, y, th), (0.0, 0.0), 0.1)
        energies.append(o.energy)
        clear.append(1.2 - y)
        x, y, th = _unicycle(x, y, th, o.u, o.w, 0.1)
    assert min(clear) > 0.25  # robot radius: no contact
    peak = int(np.argmax(energies))
    assert energies[-1] < 0.2 * energies[peak]
    # ends parallel to the wall (it left the swept path), clear of it
    assert clear[-1] > 0.3 and abs(wrap(th)) < math.radians(15)


def test_impedance_free_side_follows_an_opening_on_the_goal_side(poses) -> None:  # type: ignore[no-untyped-def]
    """Wall ahead in a corridor, goal behind on the right: OA first picks a side on range
    (a tie: left), and holds it while the wall is in the way; when the corridor opens on
    the goal side the held side yields to it (the U-turn of gen19-13, README)."""
    per = Perception(poses, PerceptionConfig())
    oa = ImpedanceAvoider(per)
    goal = (-3.0, -2.0)  # behind, on the right (alpha about -146 deg)

    def ranges(right_open: bool) -> list[float]:
        r = []
        for p in poses:
            a = math.degrees(math.atan2(math.sin(p.heading), math.cos(p.heading)))
            if abs(a) < 15.0:
                r.append(0.5)  # the end wall, head-on (+-10 deg discs) ...
            elif abs(a) < 60.0:
                r.append(0.7)  # ... and on both diagonals
            elif a < 0.0:
                r.append(3.0 if right_open else 0.7)
            else:
                r.append(0.7)
        return r

    pose = (0.0, 0.0, 0.0)
    for _ in range(5):
        closed = oa.compute(per.features(ranges(False)), pose, goal, 0.1)
    assert oa.side == 1.0 and closed.w > 0.0  # tie on range: left, and held
    for _ in range(5):
        opened = oa.compute(per.features(ranges(True)), pose, goal, 0.1)
    assert oa.side == -1.0 and opened.w < 0.0  # the goal side opened: turn right
