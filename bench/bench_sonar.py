"""Sonar ray-casting throughput and SimRobot.step rate.

    python -m bench.bench_sonar [--quick]

Full 16-disc sweeps (5 rays per 15 deg cone = 80 rays) per second in random worlds of 10, 100,
1 000 and 10 000 segments (20 m arena), with the uniform-grid index and with brute force (which
`World` picks by itself below 200 segments); then `SimRobot.step`
rates with a sonar sweep every 0.1 s of simulated time. Target: >= 500 sweeps/s at 10 000
segments with the index. Then the per-sweep cost of each sonar beam model (cone, ray,
polaroid; `docs/sonar-models.md`) with its realistic noise on, in the office and at 10 000
segments.
"""

from __future__ import annotations

import math
import time

import numpy as np

from protocol import params_for
from sim_firmware.grid import auto_cell_size
from sim_firmware.robot import SimRobot
from sim_firmware.sonar import SONAR_MODELS, SonarModel, SonarNoise
from sim_firmware.world import World, load_world

from .figures import Figure, Stats, emit
from .machine import base_parser, print_header

ARENA = 20.0  # m, square arena side
SIZES = (10, 100, 1_000, 10_000)
TARGET_SWEEPS = 500.0


def random_segments(n: int, seed: int) -> np.ndarray:
    """4 arena walls + (n - 4) random segments 0.1-1.0 m long inside it."""
    rng = np.random.default_rng(seed)
    h = ARENA / 2
    walls = np.array([[-h, -h, h, -h], [h, -h, h, h], [h, h, -h, h], [-h, h, -h, -h]])
    k = n - len(walls)
    p = rng.uniform(-h + 1, h - 1, (k, 2))
    a = rng.uniform(-math.pi, math.pi, k)
    length = rng.uniform(0.1, 1.0, k)
    seg = np.c_[p, p + length[:, None] * np.c_[np.cos(a), np.sin(a)]]
    return np.r_[walls, seg]


def sweep_rates(world: World, poses: np.ndarray, repeats: int) -> list[float]:
    model = SonarModel(params_for("p3dx-sh"))
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for x, y, th in poses:
            model.sweep(world, x, y, th)
        rates.append(len(poses) / (time.perf_counter() - t0))
    return rates


def sweep_costs(world: World, poses: np.ndarray, repeats: int, model: str) -> list[float]:
    """Per-sweep wall time (us) of `model` with its realistic noise, every pose timed alone."""
    m = SonarModel(
        params_for("p3dx-sh"), SonarNoise.realistic(model), np.random.default_rng(0), model=model
    )
    costs = []
    for _ in range(repeats):
        for x, y, th in poses:
            t0 = time.perf_counter()
            m.sweep(world, x, y, th)
            costs.append((time.perf_counter() - t0) * 1e6)
    return costs


def step_rates(world: World, dt: float, seconds: float, repeats: int) -> list[float]:
    """Steps/s driving a wiggly path (collisions included) with sonar every 0.1 s."""
    params = params_for("p3dx-sh")
    every = max(1, round(0.1 / dt))
    n = round(seconds / dt)
    rates = []
    for rep in range(repeats):
        robot = SimRobot(world, params, seed=rep, noise=True)
        t0 = time.perf_counter()
        for k in range(n):
            if k % every == 0:
                robot.sonar_ranges()
                robot.command(0.4, 0.6 * math.sin(0.3 * k * dt))
            robot.step(dt)
        rates.append(n / (time.perf_counter() - t0))
    return rates


def main() -> None:
    args = base_parser(__doc__).parse_args()
    repeats = 3 if args.quick else 7
    print_header("bench_sonar: sonar sweeps/s and SimRobot.step rate")
    rng = np.random.default_rng(0)
    h = ARENA / 2 - 1
    poses = np.c_[rng.uniform(-h, h, (200, 2)), rng.uniform(-math.pi, math.pi, 200)]
    for n in SIZES:
        seg = random_segments(n, seed=n)
        t0 = time.perf_counter()
        # Force the grid (World itself uses brute force below 200 segments, where it is faster).
        indexed = World(seg, name=f"random{n}", cell_size=auto_cell_size(seg))
        build = time.perf_counter() - t0
        brute = World(seg, name=f"random{n}", use_index=False)
        grid = indexed._grid
        assert grid is not None
        cell = f"cell {grid.cell:.3g} m, {grid.nx}x{grid.ny}"
        fast = Stats.of(sweep_rates(indexed, poses, repeats))
        target = f">= {TARGET_SWEEPS:g}/s" if n == 10_000 else ""
        emit(
            Figure(
                key=f"sonar.sweeps.index.{n}",
                name=f"sweeps/s, {n} segments, grid index",
                unit="sweeps/s",
                stats=fast,
                target=target,
                met=(fast.median >= TARGET_SWEEPS) if target else None,
                note=f"{cell}, build {build * 1e3:.1f} ms",
            )
        )
        slow_poses = poses if n <= 1_000 else poses[:20]
        slow = Stats.of(sweep_rates(brute, slow_poses, repeats))
        emit(
            Figure(
                key=f"sonar.sweeps.brute.{n}",
                name=f"sweeps/s, {n} segments, brute force",
                unit="sweeps/s",
                stats=slow,
            )
        )
    office = load_world("office")
    dense = World(random_segments(10_000, seed=10_000), name="random10000")
    # Poses inside the office's free space (start corridor) and anywhere in the dense arena.
    orng = np.random.default_rng(1)
    office_poses = np.c_[
        orng.uniform(-0.5, 1.5, 200), orng.uniform(-0.4, 0.4, 200), orng.uniform(-3.1, 3.1, 200)
    ]
    for model in SONAR_MODELS:
        for world, where in ((office, office_poses), (dense, poses)):
            emit(
                Figure(
                    key=f"sonar.cost.{model}.{world.name}",
                    name=f"sweep cost, {model} model, {world.name}, noise on",
                    unit="us",
                    stats=Stats.of(sweep_costs(world, where, repeats, model)),
                    note=f"rays per disc: {SonarModel(params_for('p3dx-sh'), model=model).rays}",
                )
            )
    seconds = 10.0 if args.quick else 30.0
    for world, dt in ((office, 0.01), (office, 0.1), (dense, 0.01)):
        emit(
            Figure(
                key=f"sim.step.{world.name}.{dt:g}",
                name=f"SimRobot.step/s, {world.name}, dt {dt:g} s, sonar every 0.1 s, noise on",
                unit="steps/s",
                stats=Stats.of(step_rates(world, dt, seconds, repeats)),
            )
        )


if __name__ == "__main__":
    main()
