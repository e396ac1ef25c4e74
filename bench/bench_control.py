"""Control-step latency and closed-loop simulation speed.

python -m bench.bench_control [--steps 20000] [--profile]
1) FusedNavigator.step on recorded office sonar sweeps: median / p99 per step (target
   median < 100 us). 2) Office episode (noise on): wall time and simulated s per wall s.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Sequence

from control.navigator import FusedNavigator
from protocol import params_for
from sim_firmware.lab.harness import run_episode
from sim_firmware.world import load_world


def bench_step(steps: int) -> tuple[float, float]:
    world = load_world("office")
    poses = params_for("p2dx").sonars
    nav = FusedNavigator(sonar_poses=poses)
    # full 16-element sweeps as the bridge passes them
    ep = run_episode(world, nav, seed=0, noise=True, max_time=120.0, record_diagnostics=False)
    from sim_firmware.robot import SimRobot

    sim = SimRobot(world, params_for("p2dx"), seed=0, noise=True)
    sweeps = []
    for p in ep.trace.true_pose:
        sim.set_true_pose(*p)
        sweeps.append([float(r) for r in sim.sonar_ranges()])
    nav.reset()
    goal = (5.0, 5.5)
    n = len(sweeps)
    times = []
    pc = time.perf_counter_ns
    for k in range(steps):
        i = k % n
        if i == 0:
            nav.reset()
        r, pose = sweeps[i], ep.trace.odom_pose[i]
        t0 = pc()
        nav.step(r, pose, goal, 0.1)
        times.append(pc() - t0)
    times.sort()
    return statistics.median(times) / 1e3, times[int(0.99 * len(times))] / 1e3


def bench_episode() -> tuple[float, float, float]:
    world = load_world("office")
    nav = FusedNavigator(sonar_poses=params_for("p2dx").sonars)
    best = []
    for _ in range(3):
        t0 = time.perf_counter()
        ep = run_episode(world, nav, seed=0, noise=True, max_time=120.0)
        best.append((time.perf_counter() - t0, ep.metrics.time))
    wall, sim = min(best)
    return wall, sim, sim / wall


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--profile", action="store_true", help="cProfile the step loop")
    a = ap.parse_args(argv)
    if a.profile:
        import cProfile
        import pstats

        cProfile.runctx(
            "bench_step(a.steps)",
            globals(),
            {"a": a, "bench_step": bench_step},
            "/tmp/bench_control.prof",
        )
        pstats.Stats("/tmp/bench_control.prof").sort_stats("tottime").print_stats(12)
    med, p99 = bench_step(a.steps)
    print(
        f"FusedNavigator.step: median {med:.1f} us, p99 {p99:.1f} us over {a.steps} steps "
        f"(target median < 100 us: {'met' if med < 100 else 'NOT met'})"
    )
    wall, sim, ratio = bench_episode()
    print(
        f"office episode (noise on, in-process SimRobot): {sim:.1f} simulated s in "
        f"{wall:.3f} s wall = {ratio:.0f} simulated s per wall s"
    )


if __name__ == "__main__":
    main()
