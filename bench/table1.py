"""Table I of Freire et al. (2004): ours beside the paper's, then the generated-world suites.

python -m bench.table1 [--seeds 20] [--suite 50] [--suites 2004,17,...] [--dev 17,19,...]
                       [--jobs 2] [--max-time 120] [--plots DIR]
Office world, sonar + odometry noise on, one run per seed: median [min-max] of every index,
success rate and collisions. Suites: the first is the tuning suite, ``--dev`` the ones looked at
while developing, the rest are held out; every navigator on every suite, then one side-by-side
table (success %, runs with contact) with pooled columns per role.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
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
        f"== Office world (docs/control-notes.md §2), {seeds} seeds, sonar+odometry noise on "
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


def _suite_run(job: tuple[str, int, int, float]) -> tuple[str, int, RunMetrics]:
    from control.worldgen import generate_world

    name, seed, i, max_time = job
    world = generate_world(seed * 1000 + i, None, f"gen{seed}-{i}")  # = generate_suite
    ep = run_episode(
        world,
        navigators()[name](),
        seed=i,
        noise=True,
        max_time=max_time,
        record_diagnostics=False,
    )
    return name, seed, ep.metrics


def suites(
    n: int, max_time: float, seeds: Sequence[int], jobs: int, dev: Sequence[int] = ()
) -> None:
    """Every navigator on every suite (worlds seed*1000+i, control.worldgen, noise on).
    ``seeds[0]`` is the tuning suite, ``dev`` the suites looked at while developing; the
    rest are held out: the target is judged on those, per suite and pooled."""
    names = list(navigators())
    work = [(name, sd, i, max_time) for sd in seeds for name in names for i in range(n)]
    t0 = time.perf_counter()
    res: dict[tuple[str, int], list[RunMetrics]] = {(a, b): [] for a in names for b in seeds}
    if jobs > 1:
        with ProcessPoolExecutor(jobs) as ex:
            out = list(ex.map(_suite_run, work, chunksize=4))
    else:
        out = [_suite_run(j) for j in work]
    for name, sd, m in out:
        res[(name, sd)].append(m)
    wall = time.perf_counter() - t0

    def role(sd: int) -> str:
        return "tuning" if sd == seeds[0] else "development" if sd in dev else "held out"

    for sd in seeds:
        print(f"\n== Generated suite seed {sd} ({role(sd)}): {n} worlds, noise on ==")
        print(
            f"{'navigator':<13}{'success':>9}{'coll':>6}{'runs w/ coll':>13}"
            + "".join(f"{k:>12}" for k in KEYS)
        )
        for name in names:
            ms = res[(name, sd)]
            succ = sum(m.success for m in ms)
            med, _ = summarize(ms)
            print(
                f"{name:<13}{100 * succ / len(ms):8.0f}%{sum(m.collisions for m in ms):6d}"
                f"{sum(m.collisions > 0 for m in ms):13d}"
                f"{med['safety'] * 1e3:10.0f}mm{med['avg_speed'] * 1e3:8.0f}mm/s"
                f"{med['smoothness']:10.2f}deg{med['distance']:9.2f}m{med['time']:9.1f}s"
            )
    print("(Table I medians over each navigator's successful runs)")
    print(f"\n== Suites side by side: success % / runs with contact ({wall:.1f} s wall) ==")
    roles = ("tuning", "development", "held out")
    groups = {r: [sd for sd in seeds if role(sd) == r] for r in roles}
    cols = [f"{sd} {role(sd)[:4]}" for sd in seeds]
    pooled = [g for r, g in groups.items() if g and r != "tuning"]
    cols += [f"all {r[:4]}" for r, g in groups.items() if g and r != "tuning"]
    print(f"{'navigator':<13}" + "".join(f"{c:>13}" for c in cols))

    def cell(ms: Sequence[RunMetrics]) -> str:
        ok = 100 * sum(m.success for m in ms) / len(ms)
        return f"{ok:.1f}% / {sum(m.collisions > 0 for m in ms)}"

    for name in names:
        cells = [cell(res[(name, sd)]) for sd in seeds]
        cells += [cell([m for sd in g for m in res[(name, sd)]]) for g in pooled]
        print(f"{name:<13}" + "".join(f"{c:>13}" for c in cells))
    held = groups["held out"]

    def met(sds: Sequence[int]) -> bool:
        f = [m for sd in sds for m in res[("fused (DIF)", sd)]]
        wins = sum(m.success for m in f)
        return (
            wins >= 0.9 * len(f)
            and all(m.collisions == 0 for m in f)
            and all(
                wins >= sum(m.success for sd in sds for m in res[(b, sd)])
                for b in names
                if b != "fused (DIF)"
            )
        )

    if held:  # paired by world: a 50-world suite resolves about +-4 points, pairs say more
        f = [m.success for sd in held for m in res[("fused (DIF)", sd)]]
        for b in names[1:]:
            o = [m.success for sd in held for m in res[(b, sd)]]
            only_f = sum(x and not y for x, y in zip(f, o, strict=True))
            only_b = sum(y and not x for x, y in zip(f, o, strict=True))
            print(f"held out, paired with {b}: fused only {only_f} worlds, {b} only {only_b}")
        each = [sd for sd in held if met([sd])]
        print(
            "held-out target (fused >= 90 %, 0 contacts, >= every baseline): "
            f"pooled {'YES' if met(held) else 'NO'}; per suite {len(each)}/{len(held)} "
            f"({', '.join(str(sd) for sd in held if sd not in each) or 'none'} short)"
        )


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--suite", type=int, default=50, help="worlds per suite (0: no suites)")
    ap.add_argument(
        "--suites",
        default="2004,17,19,23,29,31,37,41,43,47,53,0,59,61,67,71,73",
        help="suite seeds, comma separated; the first is the tuning suite (README)",
    )
    ap.add_argument(
        "--dev",
        default="17,19,23,29,31,37,41,43,47,53,0",
        help="suites looked at while developing (the rest after the first are held out)",
    )
    ap.add_argument("--jobs", type=int, default=2, help="worker processes for the suites")
    ap.add_argument("--max-time", type=float, default=120.0)
    ap.add_argument("--plots", default=None, help="directory for Figs. 8-10 (needs matplotlib)")
    a = ap.parse_args(argv)
    office(a.seeds, a.max_time, a.plots)
    if a.suite > 0:
        seeds = [int(v) for v in a.suites.split(",") if v.strip()]
        dev = [int(v) for v in a.dev.split(",") if v.strip()]
        suites(a.suite, a.max_time * 2, seeds, a.jobs, dev)


if __name__ == "__main__":
    main()
