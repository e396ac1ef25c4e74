"""Table I of Freire et al. (2004): ours beside the paper's, then the generated-world suite.

python -m bench.table1 [--seeds 20] [--suite 50] [--max-time 120] [--plots DIR]
Office world, sonar + odometry noise on, one run per seed: median [min-max] of every index,
success rate and collisions. Suite: fused navigator vs each baseline, side by side.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

from control.baselines import LowestCovarianceNavigator, PriorityNavigator, SchemaNavigator
from control.harness import Episode, run_episode
from control.metrics import HIGHER_IS_BETTER, PAPER_TABLE_I, RunMetrics
from control.navigator import FusedNavigator
from control.plots import format_table_i
from protocol import params_for
from sim_firmware.world import load_world

KEYS = ("safety", "avg_speed", "smoothness", "distance", "time")
Factory = Callable[[], Any]


def navigators() -> dict[str, Factory]:
    poses = params_for("p2dx").sonars
    return {
        "fused (DIF)": lambda: FusedNavigator(sonar_poses=poses),
        "priority": lambda: PriorityNavigator(sonar_poses=poses),
        "schema": lambda: SchemaNavigator(sonar_poses=poses),
        "lowest-cov": lambda: LowestCovarianceNavigator(sonar_poses=poses),
    }


def summarize(ms: Sequence[RunMetrics]) -> tuple[dict[str, float], dict[str, tuple[float, float]]]:
    ok = [m for m in ms if m.success] or list(ms)
    med = {k: statistics.median(getattr(m, k) for m in ok) for k in KEYS}
    spread = {k: (min(getattr(m, k) for m in ok), max(getattr(m, k) for m in ok)) for k in KEYS}
    return med, spread


def office(seeds: int, max_time: float, plots: str | None) -> bool:
    world = load_world("office")
    nav = navigators()["fused (DIF)"]()
    eps: list[Episode] = []
    t0 = time.perf_counter()
    for s in range(seeds):
        eps.append(run_episode(world, nav, seed=s, noise=True, max_time=max_time))
    wall = time.perf_counter() - t0
    ms = [e.metrics for e in eps]
    print(
        f"== Office world (control-notes §2), {seeds} seeds, sonar+odometry noise on "
        f"({wall:.1f} s wall) =="
    )
    print(" seed  ok  coll  safety_mm  speed_mm/s  smooth_deg  dist_m  time_s  goal_err_m")
    for s, m in enumerate(ms):
        print(
            f" {s:4d}  {'y' if m.success else 'N'}  {m.collisions:4d}  {m.safety * 1e3:9.0f}"
            f"  {m.avg_speed * 1e3:10.0f}  {m.smoothness:10.2f}  {m.distance:6.2f}"
            f"  {m.time:6.1f}  {m.final_goal_distance:10.2f}"
        )
    succ = sum(m.success for m in ms)
    coll = sum(m.collisions for m in ms)
    med, spread = summarize(ms)
    print(
        f"\nTable I, median [min-max] over the successful runs; success {succ}/{seeds}, "
        f"collisions {coll}"
    )
    print(format_table_i(med, spread))
    met = (
        succ == seeds
        and coll == 0
        and all(
            (med[k] >= PAPER_TABLE_I[k][0])
            if HIGHER_IS_BETTER[k]
            else (med[k] <= PAPER_TABLE_I[k][0])
            for k in KEYS
        )
    )
    print(f"targets met: {'YES' if met else 'NO'}")
    if plots:
        from control.plots import plot_energy, plot_path, plot_states

        ok = sorted((e for e in eps if e.metrics.success), key=lambda e: e.metrics.time)
        best = ok[len(ok) // 2] if ok else eps[0]  # the median-time run
        plot_path(world, best, f"{plots}/fig10_path.png")
        plot_energy(best, f"{plots}/fig8_energy.png")
        plot_states(best, f"{plots}/fig9_states.png")
        print(f"figures 8-10 (median-time run, seed {best.seed}) written to {plots}/")
    return met


def suite(n: int, max_time: float, seed: int, label: str) -> None:
    from control.worldgen import generate_suite

    worlds = generate_suite(n, seed=seed)
    print(
        f"\n== Generated suite ({label}): {n} worlds (control.worldgen, seed {seed}), noise on =="
    )
    res: dict[str, list[RunMetrics]] = {}
    for name, make in navigators().items():
        nav = make()
        t0 = time.perf_counter()
        res[name] = [
            run_episode(w, nav, seed=i, noise=True, max_time=max_time).metrics
            for i, w in enumerate(worlds)
        ]
        print(f"  {name}: {time.perf_counter() - t0:.1f} s wall")
    hdr = f"{'navigator':<13}{'success':>9}{'coll':>6}{'runs w/ coll':>13}" + "".join(
        f"{k:>12}" for k in KEYS
    )
    print(hdr)
    for name, ms in res.items():
        succ = sum(m.success for m in ms)
        med, _ = summarize(ms)
        print(
            f"{name:<13}{100 * succ / len(ms):8.0f}%{sum(m.collisions for m in ms):6d}"
            f"{sum(m.collisions > 0 for m in ms):13d}"
            f"{med['safety'] * 1e3:10.0f}mm{med['avg_speed'] * 1e3:8.0f}mm/s"
            f"{med['smoothness']:10.2f}deg{med['distance']:9.2f}m{med['time']:9.1f}s"
        )
    print("(Table I medians over each navigator's successful runs)")


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--suite", type=int, default=50)
    ap.add_argument("--max-time", type=float, default=120.0)
    ap.add_argument("--suite-seed", type=int, default=2004, help="suite used while tuning")
    ap.add_argument("--holdout-seed", type=int, default=7, help="held-out suite (-1: skip)")
    ap.add_argument("--plots", default=None, help="directory for Figs. 8-10 (needs matplotlib)")
    a = ap.parse_args(argv)
    office(a.seeds, a.max_time, a.plots)
    if a.suite > 0:
        suite(a.suite, a.max_time * 2, a.suite_seed, "tuning")
        if a.holdout_seed >= 0:
            suite(a.suite, a.max_time * 2, a.holdout_seed, "held out")


if __name__ == "__main__":
    main()
