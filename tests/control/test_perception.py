from __future__ import annotations

import math

import pytest

from control.perception import Perception, PerceptionConfig

from .conftest import corridor_ranges


@pytest.mark.parametrize("y,theta", [(0.0, 0.0), (0.2, 0.1), (-0.15, -0.3), (0.1, 0.5)])
def test_corridor_state_exact(poses, y, theta):  # type: ignore[no-untyped-def]
    p = Perception(poses, PerceptionConfig())
    f = p.features(corridor_ranges(poses, y, theta))
    assert f.wall_l and f.wall_r
    assert f.phi == pytest.approx(theta, abs=1e-9)
    assert f.x_tilde == pytest.approx(y, abs=1e-9)
    assert f.width == pytest.approx(1.4, abs=1e-9)
    assert f.in_context["CN"]
    assert f.dist_l == pytest.approx(0.7 - y, abs=1e-9)


def test_opening_and_context(poses):  # type: ignore[no-untyped-def]
    p = Perception(poses, PerceptionConfig())
    r = corridor_ranges(poses, 0.0, 0.0)
    r[0] = r[15] = 5.0  # left wall gone
    f = p.features(r)
    assert not f.wall_l and f.wall_r and f.opening_l
    assert not f.in_context["CN"] and f.in_context["WF_R"] and not f.in_context["WF_L"]
    assert f.in_context["OA"] and f.in_context["GS"]


def test_front_obstacle(poses):  # type: ignore[no-untyped-def]
    p = Perception(poses, PerceptionConfig())
    r = [5.0] * 16
    r[3] = r[4] = 0.5
    f = p.features(r)
    assert f.obstacle and f.d_f == 0.5 and f.min_range == 0.5
    assert math.isclose(f.d_fl, 3.0)


def test_goal_clearance_band_sees_an_l_corner_opening(poses) -> None:  # type: ignore[no-untyped-def]
    """Wall 0.6 m ahead, open to the right (an L-corner): the band toward -90 deg is free,
    the +-45 deg cone (the diagonal discs see the end wall) is not."""
    import math

    from control.perception import Perception, PerceptionConfig

    r = [3.0] * 16
    r[3] = r[4] = 0.45
    r[5], r[6] = 0.55, 0.75  # end wall seen by the -30 / -50 deg discs
    r[0] = r[15] = 0.5  # left wall
    band = Perception(poses, PerceptionConfig())
    cone = Perception(poses, PerceptionConfig(goal_band=0.0))
    rr = band.features(r).r
    assert band.clearance_toward(rr, -math.pi / 2) > 2.0
    assert cone.clearance_toward(rr, -math.pi / 2) < 1.0
    assert band.clearance_toward(rr, math.radians(170.0)) == 0.0  # behind: nothing seen
