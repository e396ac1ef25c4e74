"""Fast in-process closed loop: navigator <-> ``sim_firmware.robot.SimRobot`` (no serial, no
sleeping). The navigator sees odometry and sonar only.

A run ends the way the daemon ends a goal (``control.outcome.judge_arrival``, the one arrival
rule): when the navigator's own pose estimate says it has arrived, or at ``max_time``. It is
then judged by the TRUE pose: success means the true final position is within
``goal_tolerance`` of the goal, whatever the navigator believed. So passing near the goal
counts for nothing, and a run that stops a metre off while "reached" is a failure.

The estimate is ``diag.pose`` with ``diag.pose_cov`` when the navigator's step diagnostics
carry them (FusedNavigator and the baselines built on it). A navigator without them (the
schema baseline, test stubs) is judged on the odometry it steers by, with unknown uncertainty:
it can only end ``reached_uncertain`` or ``timeout``. Odometry starts at the world start, so
estimate, odometry and truth share one frame and their end-pose errors compare directly.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

from control.calibration import SpinCalibration, spin_rotation_factor
from control.navigator import Navigator
from control.outcome import ArrivalConfig, ArrivalJudgement, judge_arrival
from control.perception import PAPER_SONARS

from ..odometry import OdometryNoise
from .metrics import RunMetrics, compute_metrics

Pose = tuple[float, float, float]
Outcome = Literal["reached", "reached_uncertain", "timeout"]
SONAR_MODELS = ("cone", "ray", "polaroid")


@dataclass
class Trace:
    t: list[float] = field(default_factory=list)
    true_pose: list[Pose] = field(default_factory=list)
    odom_pose: list[Pose] = field(default_factory=list)
    u: list[float] = field(default_factory=list)
    w: list[float] = field(default_factory=list)
    min_range: list[float] = field(default_factory=list)
    diag: list[Any] = field(default_factory=list)  # navigator diagnostics per step (optional)
    est_pose: list[Pose] = field(default_factory=list)  # the navigator's estimate per step


@dataclass(frozen=True, slots=True)
class PoseError:
    """|estimate - truth| at one instant: position (m) and heading (rad, wrapped, >= 0)."""

    position: float
    heading: float


def pose_error(est: Sequence[float], true: Sequence[float]) -> PoseError:
    return PoseError(
        math.hypot(est[0] - true[0], est[1] - true[1]),
        abs(math.remainder(est[2] - true[2], math.tau)),
    )


@dataclass
class Episode:
    metrics: RunMetrics  # Table I indexes on the true path; success = true end within tolerance
    trace: Trace
    world_name: str = ""
    seed: int = 0
    outcome: Outcome = "timeout"  # how the run ended, as the daemon would report it
    claim: ArrivalJudgement | None = None  # the arrival judgement that ended it (None: timeout)
    estimate_error: PoseError | None = None  # the navigator's estimate vs truth at the end
    odometry_error: PoseError | None = None  # raw odometry vs truth at the end
    sonar_model: str = "cone"

    @property
    def true_distance(self) -> float:
        """m, true final position to the goal."""
        return self.metrics.final_goal_distance


def _check_sonar_model(sonar_model: str) -> None:
    from sim_firmware.robot import SimRobot

    if sonar_model not in SONAR_MODELS:
        raise ValueError(f"sonar_model {sonar_model!r}: expected one of {SONAR_MODELS}")
    if sonar_model != "cone" and "sonar_model" not in inspect.signature(SimRobot).parameters:
        raise ValueError(
            f"sonar_model {sonar_model!r} needs SimRobot(sonar_model=...), which this "
            "sim_firmware does not have yet (only 'cone' is available)"
        )


def sonar_model_available(sonar_model: str) -> bool:
    """True if the emulator in this checkout can simulate ``sonar_model``."""
    try:
        _check_sonar_model(sonar_model)
    except ValueError:
        return False
    return True


def _sim_robot(
    world: Any,
    seed: int,
    noise: bool,
    robot: str,
    sonar_model: str,
    odometry: OdometryNoise | None,
) -> Any:
    """The emulated robot of a run: its odometry's systematic errors follow from ``seed``, so
    two robots made with one seed are the same robot (``spin_calibration``)."""
    from protocol import params_for
    from sim_firmware.robot import SimRobot

    _check_sonar_model(sonar_model)
    extra: dict[str, Any] = {} if sonar_model == "cone" else {"sonar_model": sonar_model}
    if odometry is not None:
        extra["odometry_noise"] = odometry
    return SimRobot(world, params_for(robot), seed=seed, noise=noise, **extra)


def spin_calibration(
    world: Any,
    *,
    seed: int,
    noise: bool,
    robot: str = "p2dx",
    sonar_model: str = "cone",
    odometry: OdometryNoise | None = None,
    rate: float = 0.5,
    turns: float = 2.2,
    dt: float = 0.1,
) -> SpinCalibration:
    """The robot of ``run_episode(..., seed=seed)`` spun in place at its start (``rate``
    rad/s, ``turns`` odometric turns), calibrated as ``pioneer-bridge calibrate`` does it
    (``control.calibration``): a user calibrating once before the run."""
    sim = _sim_robot(world, seed, noise, robot, sonar_model, odometry)
    headings: list[float] = []
    ranges: list[list[float]] = []
    unwrapped, prev = 0.0, float(sim.odom_pose[2])
    while unwrapped < turns * 2.0 * math.pi:
        th = float(sim.odom_pose[2])
        unwrapped += math.remainder(th - prev, 2.0 * math.pi)
        prev = th
        headings.append(unwrapped)
        ranges.append([float(r) for r in sim.sonar_ranges()])
        sim.command(0.0, rate)
        sim.step(dt)
    return spin_rotation_factor(headings, ranges)


def true_rotation_factor(
    world: Any, *, seed: int, odometry: OdometryNoise | None = None, robot: str = "p2dx"
) -> float:
    """The rotation factor (odometric / true turn) of the robot of ``run_episode(...,
    seed=seed, noise=True, odometry=odometry)``: what a perfect calibration would measure (the
    lab's ceiling for one). The odometry's errors have their own seeded stream, so the sonar
    model plays no part."""
    sim = _sim_robot(world, seed, True, robot, "cone", odometry)
    return float(sim.odometry.rotation_factor)


def run_episode(
    world: Any,
    navigator: Navigator,
    *,
    seed: int,
    noise: bool,
    max_time: float = 120.0,
    goal_tolerance: float = 0.25,
    dt: float = 0.1,
    robot: str = "p2dx",
    goal: tuple[float, float] | None = None,
    safety_sonars: Sequence[int] = PAPER_SONARS,
    record_diagnostics: bool = True,
    sonar_model: str = "cone",
    arrival: ArrivalConfig | None = None,
    odometry: OdometryNoise | None = None,
) -> Episode:
    """Run one episode until the navigator's estimate has arrived (``judge_arrival`` with
    ``goal_tolerance``, ``arrival``) or ``max_time`` simulated seconds elapse; success is the
    TRUE final position within ``goal_tolerance`` of the goal. ``world`` is a
    ``sim_firmware.world.World``; ``sonar_model`` is the emulator's ("cone", "ray",
    "polaroid"). ``odometry``: the odometry error model (default: realistic with ``noise``;
    ``OdometryNoise()`` is perfect odometry, which measures navigation with a right pose).
    The robot is not commanded after the step that ends the run."""
    g = goal if goal is not None else world.goal
    if g is None:
        raise ValueError(f"world {world.name!r} has no goal")
    gx, gy = float(g[0]), float(g[1])
    sim = _sim_robot(world, seed, noise, robot, sonar_model, odometry)
    navigator.reset()
    tr = Trace()
    t = 0.0
    steps = round(max_time / dt)
    ss = tuple(safety_sonars)
    travelled = 0.0  # m of odometry path (the daemon's measure, bridge/modes.py)
    claim: ArrivalJudgement | None = None
    last_odom: Pose | None = None
    est: Pose = tuple(float(v) for v in sim.odom_pose)  # type: ignore[assignment]
    for k in range(steps + 1):
        true: Pose = tuple(float(v) for v in sim.true_pose)  # type: ignore[assignment]
        odom: Pose = tuple(float(v) for v in sim.odom_pose)  # type: ignore[assignment]
        ranges = [float(r) for r in sim.sonar_ranges()]
        tr.t.append(t)
        tr.true_pose.append(true)
        tr.odom_pose.append(odom)
        tr.min_range.append(min(ranges[i] for i in ss))
        if last_odom is not None:
            travelled += math.hypot(odom[0] - last_odom[0], odom[1] - last_odom[1])
        last_odom = odom
        u, w, diag = navigator.step(ranges, odom, (gx, gy), dt)
        if record_diagnostics:
            tr.diag.append(diag)
        p = getattr(diag, "pose", None)
        est = (float(p[0]), float(p[1]), float(p[2])) if p is not None else odom
        tr.est_pose.append(est)
        cov = getattr(diag, "pose_cov", None) if p is not None else None
        claim = judge_arrival(
            math.hypot(est[0] - gx, est[1] - gy), cov, goal_tolerance, travelled, arrival
        )
        if claim is not None or k == steps:
            tr.u.append(0.0)
            tr.w.append(0.0)
            break
        tr.u.append(u)
        tr.w.append(w)
        sim.command(u, w)
        sim.step(dt)
        t += dt
    last = tr.true_pose[-1]
    d_true = math.hypot(last[0] - gx, last[1] - gy)
    m = compute_metrics(
        tr.t,
        tr.true_pose,
        tr.min_range,
        collisions=int(sim.collisions),
        success=d_true <= goal_tolerance,
        final_goal_distance=d_true,
    )
    return Episode(
        m,
        tr,
        getattr(world, "name", ""),
        seed,
        outcome=claim.outcome if claim is not None else "timeout",
        claim=claim,
        estimate_error=pose_error(est, last),
        odometry_error=pose_error(tr.odom_pose[-1], last),
        sonar_model=sonar_model,
    )
