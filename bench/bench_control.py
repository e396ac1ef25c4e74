"""Control-step latency and closed-loop simulation speed.

python -m bench.bench_control [--steps 20000] [--profile]
1) FusedNavigator.step on recorded office sonar sweeps: median / p99 per step (target
   median < 100 us). 2) Office episode (noise on): wall time and simulated s per wall s.
3) The safety governor's memory on a robot standing still (the see-through test runs only
   then, control/safety.py): SafetyGovernor.observe min / median / max, test on and off.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Sequence

from control.navigator import FusedNavigator
from control.perception import Perception, PerceptionConfig
from control.safety import GovernorConfig, SafetyGovernor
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


def bench_still(steps: int) -> dict[bool, tuple[float, float, float]]:
    """SafetyGovernor.observe, us (min, median, max), on a robot that drove 1.5 s along the
    office corridor beside the box, then stands: fresh noisy sweeps, see-through test on/off."""
    from sim_firmware.robot import SimRobot

    world = load_world("office")
    params = params_for("p2dx")
    perception = Perception(params.sonars, PerceptionConfig())
    out = {}
    for on in (True, False):
        sim = SimRobot(world, params, seed=0, noise=True)
        gov = SafetyGovernor(perception, GovernorConfig(see_through=on))
        pose = (1.6, 0.3, 0.0)
        for k in range(15):  # 0.45 m at 0.3 m/s, then still
            pose = (1.6 + 0.03 * k, 0.3, 0.0)
            sim.set_true_pose(*pose)
            gov.observe(perception.features([float(r) for r in sim.sonar_ranges()]).r, pose, 0.1)
        sweeps = [
            perception.features([float(r) for r in sim.sonar_ranges()]).r for _ in range(steps)
        ]
        times = []
        pc = time.perf_counter_ns
        for r in sweeps:
            t0 = pc()
            gov.observe(r, pose, 0.1)
            times.append(pc() - t0)
        times.sort()
        out[on] = (times[0] / 1e3, statistics.median(times) / 1e3, times[-1] / 1e3)
    return out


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
    for on, (lo, med, hi) in bench_still(min(a.steps, 2000)).items():
        print(
            f"SafetyGovernor.observe, robot standing, see-through test {'on ' if on else 'off'}: "
            f"min / median / max {lo:.1f} / {med:.1f} / {hi:.1f} us"
        )
    wall, sim, ratio = bench_episode()
    print(
        f"office episode (noise on, in-process SimRobot): {sim:.1f} simulated s in "
        f"{wall:.3f} s wall = {ratio:.0f} simulated s per wall s"
    )


if __name__ == "__main__":
    main()
