"""Short closed-loop runs with the in-process SimRobot (no serial, no sleeping)."""

from __future__ import annotations

import inspect
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pytest

from control.navigator import FusedNavigator, NavigatorConfig, StepDiagnostics
from protocol import params_for
from sim_firmware.lab.harness import SONAR_MODELS, run_episode, sonar_model_available
from sim_firmware.robot import SimRobot
from sim_firmware.world import World, load_world

Pose = tuple[float, float, float]
TINY = ((1e-6, 0.0, 0.0), (0.0, 1e-6, 0.0), (0.0, 0.0, 1e-6))


def test_office_reaches_goal_without_collision() -> None:
    world = load_world("office")
    nav = FusedNavigator(sonar_poses=params_for("p2dx").sonars)
    t0 = time.perf_counter()
    ep = run_episode(world, nav, seed=1, noise=True, max_time=100.0)
    wall = time.perf_counter() - t0
    m = ep.metrics
    assert m.success, m  # judged by the true pose, at the navigator's own claim
    assert ep.outcome in ("reached", "reached_uncertain")
    assert m.collisions == 0
    assert m.final_goal_distance <= 0.25
    assert ep.claim is not None and ep.claim.distance <= 0.125  # its estimate said "here"
    assert ep.estimate_error is not None and ep.estimate_error.position <= 0.25
    assert m.time < 100.0 and wall < 0.2 * m.time  # far faster than real time
    d = ep.trace.diag[0]
    assert isinstance(d, StepDiagnostics)
    assert set(d.controllers) == {"CN", "WF_L", "WF_R", "GS", "OA"}
    assert any(x.phase_change for x in ep.trace.diag)
    assert all(x.controllers["OA"].active for x in ep.trace.diag)  # Sec. IV: OA always on


def test_episode_is_deterministic_per_seed() -> None:
    world = load_world("office")
    nav = FusedNavigator(sonar_poses=params_for("p2dx").sonars)
    a = run_episode(world, nav, seed=3, noise=True, max_time=15.0)
    b = run_episode(world, nav, seed=3, noise=True, max_time=15.0)
    assert a.trace.true_pose == b.trace.true_pose


def _slot_world() -> World:
    """A room with a 0.45 m slot (narrower than the 0.5 m robot) straight between the start
    and the goal; the way round the two boxes is open."""

    def box(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
        return [[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]]

    seg = box(-1, -2.5, 6, 2.5) + box(1.5, 0.225, 1.8, 1.2) + box(1.5, -1.2, 1.8, -0.225)
    return World(np.array(seg, dtype=float), goal=(4.0, 0.0), name="slot")


def test_stuck_in_front_of_a_narrow_slot_escapes_and_goes_round() -> None:
    """Aimed at a slot it cannot pass, the robot stops short (the lateral forces cancel and
    the speed caps hold u at 0). Without the stuck escape it often stays there for good;
    with it the spot is remembered as a dead end and the robot turns away and goes round
    (8 seeds; measured 7/8 with, 4/8 without)."""
    world = _slot_world()
    poses = params_for("p2dx").sonars
    reached = {}
    for stuck_time in (3.0, 0.0):
        nav = FusedNavigator(NavigatorConfig(stuck_time=stuck_time), sonar_poses=poses)
        eps = [run_episode(world, nav, seed=s, noise=True, max_time=60) for s in range(8)]
        assert all(e.metrics.collisions == 0 for e in eps)
        reached[stuck_time] = sum(e.metrics.success for e in eps)
    assert reached[3.0] >= 6 and reached[0.0] <= 4


@dataclass
class _Diag:
    pose: Pose
    pose_cov: tuple[tuple[float, float, float], ...] | None


class ClaimsArrival:
    """Stands still and reports its estimate on the goal: a liar, with or without a
    covariance that backs the lie."""

    def __init__(self, cov: tuple[tuple[float, float, float], ...] | None) -> None:
        self.cov = cov

    def reset(self) -> None:
        pass

    def step(
        self, ranges: Sequence[float], pose: Pose, goal: tuple[float, float], dt: float
    ) -> tuple[float, float, _Diag]:
        return 0.0, 0.0, _Diag((goal[0], goal[1], pose[2]), self.cov)


class LaggingEstimate:
    """Drives straight at 0.3 m/s with an estimate 1 m behind its odometry: the true pose
    passes through the goal before the estimate arrives."""

    def reset(self) -> None:
        pass

    def step(
        self, ranges: Sequence[float], pose: Pose, goal: tuple[float, float], dt: float
    ) -> tuple[float, float, _Diag]:
        x, y, th = pose
        return 0.3, 0.0, _Diag((x - math.cos(th), y - math.sin(th), th), TINY)


class StandsStill:
    """No diagnostics at all: judged on its odometry, uncertainty unknown."""

    def reset(self) -> None:
        pass

    def step(
        self, ranges: Sequence[float], pose: Pose, goal: tuple[float, float], dt: float
    ) -> tuple[float, float, None]:
        return 0.0, 0.0, None


def _hall() -> World:
    seg = [[-1, -2, 8, -2], [8, -2, 8, 2], [8, 2, -1, 2], [-1, 2, -1, -2]]
    return World(np.array(seg, dtype=float), goal=(3.0, 0.0), name="hall")


@pytest.mark.parametrize(("cov", "outcome"), [(TINY, "reached"), (None, "reached_uncertain")])
def test_a_false_claim_ends_the_run_and_fails_by_truth(cov, outcome) -> None:  # type: ignore[no-untyped-def]
    ep = run_episode(_hall(), ClaimsArrival(cov), seed=0, noise=True, max_time=30.0)
    assert ep.outcome == outcome
    assert ep.metrics.time == 0.0 and len(ep.trace.t) == 1  # it ended on the first claim
    assert not ep.metrics.success
    assert ep.true_distance == pytest.approx(3.0)
    assert ep.estimate_error is not None and ep.estimate_error.position == pytest.approx(3.0)
    assert ep.odometry_error is not None and ep.odometry_error.position == pytest.approx(0.0)


def test_passing_through_the_goal_counts_for_nothing() -> None:
    ep = run_episode(_hall(), LaggingEstimate(), seed=0, noise=False, max_time=30.0)
    near = min(math.hypot(x - 3.0, y) for x, y, _ in ep.trace.true_pose)
    assert near < 0.05  # the robot truly drove through the goal ...
    assert ep.outcome == "reached" and not ep.metrics.success  # ... and claimed 1 m past it
    assert ep.true_distance == pytest.approx(1.0, abs=0.15)
    assert ep.estimate_error is not None and ep.estimate_error.position == pytest.approx(1.0)


def test_without_an_estimate_a_navigator_times_out_on_its_odometry() -> None:
    ep = run_episode(_hall(), StandsStill(), seed=0, noise=True, max_time=2.0)
    assert ep.outcome == "timeout" and ep.claim is None and not ep.metrics.success
    assert ep.metrics.time == pytest.approx(2.0)
    assert ep.trace.est_pose[-1] == ep.trace.odom_pose[-1]


def test_sonar_model_is_checked() -> None:
    with pytest.raises(ValueError, match="sonar_model"):
        run_episode(_hall(), StandsStill(), seed=0, noise=False, max_time=0.1, sonar_model="x")
    has = "sonar_model" in inspect.signature(SimRobot).parameters
    for model in SONAR_MODELS[1:]:
        assert sonar_model_available(model) == has
        if has:
            ep = run_episode(_hall(), StandsStill(), seed=0, noise=False, max_time=0.2,
                             sonar_model=model)  # fmt: skip
            assert ep.sonar_model == model
        else:  # until the emulator has the model: a clear error, not a silent cone run
            with pytest.raises(ValueError, match="only 'cone'"):
                run_episode(_hall(), StandsStill(), seed=0, noise=False, max_time=0.1,
                            sonar_model=model)  # fmt: skip
