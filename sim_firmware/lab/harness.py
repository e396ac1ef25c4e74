"""Fast in-process closed loop: navigator <-> ``sim_firmware.robot.SimRobot`` (no serial, no
sleeping). The navigator sees odometry and sonar only; success and metrics use the true pose.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from control.navigator import Navigator
from control.perception import PAPER_SONARS

from .metrics import RunMetrics, compute_metrics

Pose = tuple[float, float, float]


@dataclass
class Trace:
    t: list[float] = field(default_factory=list)
    true_pose: list[Pose] = field(default_factory=list)
    odom_pose: list[Pose] = field(default_factory=list)
    u: list[float] = field(default_factory=list)
    w: list[float] = field(default_factory=list)
    min_range: list[float] = field(default_factory=list)
    diag: list[Any] = field(default_factory=list)  # navigator diagnostics per step (optional)


@dataclass
class Episode:
    metrics: RunMetrics
    trace: Trace
    world_name: str = ""
    seed: int = 0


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
) -> Episode:
    """Run one episode until the true pose is within ``goal_tolerance`` of the goal or
    ``max_time`` simulated seconds elapse. ``world`` is a ``sim_firmware.world.World``."""
    from protocol import params_for
    from sim_firmware.robot import SimRobot

    g = goal if goal is not None else world.goal
    if g is None:
        raise ValueError(f"world {world.name!r} has no goal")
    gx, gy = float(g[0]), float(g[1])
    sim = SimRobot(world, params_for(robot), seed=seed, noise=noise)
    navigator.reset()
    tr = Trace()
    t = 0.0
    success = False
    steps = round(max_time / dt)
    ss = tuple(safety_sonars)
    for _ in range(steps + 1):
        true = tuple(float(v) for v in sim.true_pose)
        odom = tuple(float(v) for v in sim.odom_pose)
        ranges = [float(r) for r in sim.sonar_ranges()]
        tr.t.append(t)
        tr.true_pose.append(true)  # type: ignore[arg-type]
        tr.odom_pose.append(odom)  # type: ignore[arg-type]
        tr.min_range.append(min(ranges[i] for i in ss))
        if math.hypot(true[0] - gx, true[1] - gy) <= goal_tolerance:
            success = True
            tr.u.append(0.0)
            tr.w.append(0.0)
            break
        if len(tr.t) > steps:
            tr.u.append(0.0)
            tr.w.append(0.0)
            break
        u, w, diag = navigator.step(ranges, odom, (gx, gy), dt)  # type: ignore[arg-type]
        tr.u.append(u)
        tr.w.append(w)
        if record_diagnostics:
            tr.diag.append(diag)
        sim.command(u, w)
        sim.step(dt)
        t += dt
    last = tr.true_pose[-1]
    m = compute_metrics(
        tr.t,
        tr.true_pose,
        tr.min_range,
        collisions=int(sim.collisions),
        success=success,
        final_goal_distance=math.hypot(last[0] - gx, last[1] - gy),
    )
    return Episode(m, tr, getattr(world, "name", ""), seed)
