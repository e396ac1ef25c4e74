"""Planned vs paper navigation on worlds with dead-end traps and rooms (issue 11).

python -m bench.planned [--worlds 10] [--suite 11] [--models cone,ray,polaroid]
                        [--modes paper,planned,planned+map] [--max-time 180] [--jobs 1]
                        [--family classic] [--verbose]

Worlds: hand-built dead-end traps (``trap_world``: the corridor that points at the goal is
closed, the goal room is reached around it) and the seeded generator (``lab.worldgen``).
Each run ends like a goal in the daemon: ``control.outcome.judge_arrival`` on the navigator's
pose estimate and covariance (tolerance 0.25 m), or the time limit. Success = the TRUE final
pose within 0.25 m of the goal. Per mode and sonar model: success, contacts, median path
length / shortest path (A* on the true walls inflated by the robot radius), end-pose error
p50/p95, and the cost of mapping + planning + MCL per 10 Hz step (median, p99, max).
Modes: ``paper`` (the reactive fused navigator), ``planned`` (online grid + planner),
``planned+map`` (the world given as a map: MCL from a start pose wrong by up to 1 m / 20 deg).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from control.occupancy import GridConfig, OccupancyGrid
from control.outcome import judge_arrival
from control.planned import PlannedNavigator, make_navigator
from control.planner import PlannerConfig, cost_grid
from protocol import params_for
from sim_firmware.lab.worldgen import (
    CELL,
    ORIGIN,
    SIZE,
    generate_world,
    reachable,
    segments_from_grid,
)
from sim_firmware.robot import SimRobot
from sim_firmware.world import World

TOL = 0.25


def _paint(free: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> None:
    def c(v: float) -> int:
        return round((v - ORIGIN) / CELL)

    free[c(y0) : c(y1), c(x0) : c(x1)] = True


def trap_world(variant: int = 0) -> World:
    """A corridor straight at the goal that ends in a wall; the goal room behind that wall is
    entered from a parallel corridor reached by a side branch near the start. ``variant``
    mirrors (odd) and lengthens the trap (variant // 2 x 1 m)."""
    free = np.zeros((SIZE, SIZE), dtype=bool)
    extra = float(variant // 2)
    end = 8.0 + extra
    _paint(free, -1.0, -0.75, end, 0.75)  # the trap corridor, closed at x = end
    _paint(free, 2.0, 0.75, 3.5, 4.5)  # side branch up
    _paint(free, 2.0, 3.0, end + 4.0, 4.5)  # parallel corridor
    _paint(free, end + 2.5, -2.5, end + 4.0, 3.0)  # down to the room's door
    _paint(free, end + 0.2, -2.5, end + 2.5, 2.0)  # the goal room, wall 0.2 m behind the trap
    goal = (end + 1.2, 0.0)
    if not reachable(free, (0.0, 0.0), goal, 0.35):
        raise RuntimeError("trap world not solvable")
    seg = segments_from_grid(free)
    if variant % 2:
        seg = seg * np.array([1.0, -1.0, 1.0, -1.0])
    return World(segments=seg, start=(0.0, 0.0, 0.0), goal=goal, name=f"trap{variant}")


def worlds(n: int, suite: int, family: str = "classic") -> list[World]:
    """Half hand-built traps, half generated worlds (suite seed ``suite``; ``family`` other
    than classic needs sim_firmware.lab.worldgen's families)."""
    out = [trap_world(v) for v in range((n + 1) // 2)]
    kw: dict[str, Any] = {} if family == "classic" else {"family": family}
    out += [
        generate_world(suite * 1000 + i, None, f"{family}{suite}-{i}", **kw) for i in range(n // 2)
    ]
    return out


def shortest_path(world: World, radius: float = 0.25) -> float:
    """Length (m) of the 8-connected 10 cm grid path for a disc of ``radius`` on the true walls."""
    x0, y0, x1, y1 = world.bounds
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    size = max(x1 - x0, y1 - y0) + 4.0
    g = OccupancyGrid([], "ray", GridConfig(size=size, margin=0.0), (cx, cy))
    g.add_segments(world.segments)
    cfg = PlannerConfig(lethal=radius, inflate=0.0, soft=0.0, unknown_cost=1.0, max_expand=10**7)
    cg = cost_grid([g], cfg, (x0 - 1, y0 - 1, x1 + 1, y1 + 1))
    assert world.goal is not None
    plan = cg.astar(world.start[:2], world.goal)
    p = np.asarray(plan.path)
    return float(np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1])).sum()) if plan.found else math.nan


@dataclass
class Run:
    world: str
    mode: str
    model: str
    success: bool
    outcome: str
    contacts: int
    path: float
    shortest: float
    err: float  # end-pose estimate error (m)
    true_dist: float
    costs: list[float]


def run(world: World, mode: str, model: str, seed: int, max_time: float, dt: float = 0.1) -> Run:
    params = params_for("p2dx")
    sim = SimRobot(world, params, seed=seed, noise=True, sonar_model=model)
    from control.navigator import NavigatorConfig

    cfg = NavigatorConfig(sonar_model=model)
    assert world.goal is not None
    goal = world.goal
    if mode == "paper":
        nav = make_navigator("paper", cfg, sonar_poses=params.sonars)
    else:
        init = None
        mdata = None
        if mode == "planned+map":
            rng = np.random.default_rng(seed + 7919)
            a = rng.uniform(0, math.tau)
            x, y, th = world.start
            init = (x + math.cos(a), y + math.sin(a), th + math.radians(20.0) * rng.choice((-1, 1)))
            mdata = world
        nav = PlannedNavigator(
            cfg,
            sonar_poses=params.sonars,
            map_data=mdata,
            initial_pose=init,
            timer=time.process_time,  # CPU time: the machine is shared
        )
    nav.reset()
    costs: list[float] = []
    outcome = "timeout"
    steps = round(max_time / dt)
    est = sim.odom_pose
    for _ in range(steps):
        ranges = [float(r) for r in sim.sonar_ranges()]
        u, w, d = nav.step(ranges, sim.odom_pose, goal, dt)
        if mode != "paper":
            costs.append(d.cost)
        est = d.pose
        j = judge_arrival(math.hypot(goal[0] - est[0], goal[1] - est[1]), d.pose_cov, TOL)
        if j is not None:
            outcome = j.outcome
            break
        sim.command(u, w)
        sim.step(dt)
    tx, ty, _ = sim.true_pose
    td = math.hypot(tx - goal[0], ty - goal[1])
    return Run(
        world.name,
        mode,
        model,
        td <= TOL,
        outcome,
        int(sim.collisions),
        float(sim.distance),
        shortest_path(world),
        math.hypot(tx - est[0], ty - est[1]),
        td,
        costs,
    )


def _job(args: tuple[int, str, str, int, int, float, str]) -> Run:
    i, mode, model, n, suite, max_time, family = args
    return run(worlds(n, suite, family)[i], mode, model, seed=i, max_time=max_time)


def _pct(v: Sequence[float], q: float) -> float:
    return float(np.percentile(v, q)) if len(v) else math.nan


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, default=10)
    ap.add_argument("--suite", type=int, default=11)
    ap.add_argument("--models", default="cone,ray,polaroid")
    ap.add_argument("--modes", default="paper,planned,planned+map")
    ap.add_argument("--max-time", type=float, default=180.0)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument(
        "--family", default="classic", help="sim_firmware.lab.worldgen family (classic, ...)"
    )
    ap.add_argument("--verbose", action="store_true")
    a = ap.parse_args(argv)
    models, modes = a.models.split(","), a.modes.split(",")
    jobs = [
        (i, m, s, a.worlds, a.suite, a.max_time, a.family)
        for m in modes
        for s in models
        for i in range(a.worlds)
    ]
    t0 = time.perf_counter()
    if a.jobs > 1:
        with ProcessPoolExecutor(a.jobs) as ex:
            res = list(ex.map(_job, jobs))
    else:
        res = [_job(j) for j in jobs]
    print(
        f"{len(res)} runs, {time.perf_counter() - t0:.0f} s wall; worlds: "
        f"{(a.worlds + 1) // 2} traps + {a.worlds // 2} generated ({a.family}, suite {a.suite})"
    )
    if a.verbose:
        for r in res:
            print(
                f"  {r.world:<9} {r.mode:<12} {r.model:<9} ok={int(r.success)} "
                f"{r.outcome:<17} true {r.true_dist:5.2f} m  err {r.err:4.2f} m  "
                f"path {r.path:5.1f}/{r.shortest:4.1f} m  contacts {r.contacts}"
            )
    print(
        f"{'mode':<12}{'model':<10}{'success':>8}{'contact':>8}{'path/short':>11}"
        f"{'err p50':>8}{'err p95':>8}{'cost p50':>10}{'p99':>8}{'max':>8}"
    )
    for m in modes:
        for s in models:
            rs = [r for r in res if r.mode == m and r.model == s]
            ok = [r for r in rs if r.success]
            ratio = statistics.median(r.path / r.shortest for r in ok) if ok else math.nan
            errs = [r.err for r in rs]
            cs = [c * 1e3 for r in rs for c in r.costs]
            print(
                f"{m:<12}{s:<10}{100 * len(ok) / len(rs):7.0f}%"
                f"{sum(r.contacts > 0 for r in rs):8d}{ratio:11.2f}"
                f"{_pct(errs, 50):8.2f}{_pct(errs, 95):8.2f}"
                f"{_pct(cs, 50):8.2f}ms{_pct(cs, 99):8.1f}{max(cs, default=math.nan):8.1f}"
            )


if __name__ == "__main__":
    main()
