"""Table I of Freire et al. (2004) on the office world, then generated-world suites, all judged
by the TRUE pose (lab/harness.py: a run ends when the navigator's own estimate says it has
arrived, ``control.outcome.judge_arrival``, or at the time limit).

python -m bench.table1 [--seeds 20] [--office-models cone,polaroid]
                       [--suite 20] [--families classic,rotated,office,diagonal,trap,clutter]
                       [--models cone,ray,polaroid] [--navs fused,paper,planned,planned-map]
                       [--no-baselines]
                       [--dev 17] [--held 59] [--held-out] [--jobs 2] [--max-time 120]
                       [--odometry realistic|perfect|heading-perfect|no-rotation]
                       [--calibrate [spin|truth|learned|spin-learned]] [--warmups N]
                       [--json FILE] [--plots DIR]

Office world (sonar + odometry noise on, one run per seed): for each office sonar model, the
Table I indexes (median [min-max] over the truly successful runs) beside the paper's, success,
outcomes and the end-pose error. Suites (lab.worldgen families, worlds seed*1000+i, noise
on, simulator seed i, time limit 2 x --max-time): for each family, sonar model and navigator:
true success within 0.25 m; precision of "reached" (truly within 0.25 m / reported reached);
end-pose error p50/p90 of the navigator's estimate and of raw odometry; contacts. The
development part (``--dev`` suite seeds) is always run; the held-out part (``--held``) only
with ``--held-out`` (for reports: do not look at it while tuning). "paper" is
``NavigatorConfig.paper()`` (the paper's architecture, every extension off). The baselines
(priority, schema, lowest-cov) run on the cone model only, to save time. ``fused-raw`` and
``planned-raw`` are fused and planned with every odometry correction off (raw odometry, the
localisation switches of docs/localization.md). ``--odometry perfect`` turns the odometry
error off in the suites (sonar noise stays on): with a ``-raw`` navigator that is navigation
with the true pose (its ceiling); beside the corrected navigator it is what the corrections
cost when there is nothing to correct (control/README, ninth round). ``heading-perfect`` keeps
only the distance errors (wheel scale, distance walk) and ``no-rotation`` drops only the
wheelbase error: they split what the heading and the turns cost (control/README, tenth round).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from functools import lru_cache
from typing import Any

from control.calibration import CalibrationError
from control.localization import OdometryCalibration
from control.navigator import FusedNavigator, NavigatorConfig
from control.planned import PlannedNavigator
from protocol import params_for
from sim_firmware.lab.baselines import LowestCovarianceNavigator, PriorityNavigator, SchemaNavigator
from sim_firmware.lab.harness import (
    Episode,
    run_episode,
    sonar_model_available,
    spin_calibration,
    true_rotation_factor,
)
from sim_firmware.lab.metrics import HIGHER_IS_BETTER, PAPER_TABLE_I, RunMetrics
from sim_firmware.lab.plots import format_table_i
from sim_firmware.odometry import OdometryNoise
from sim_firmware.world import load_world

KEYS = ("safety", "avg_speed", "smoothness", "distance", "time")
TOL = 0.25  # m, goal tolerance: the arrival rule's and the true-success radius
BASELINES = ("priority", "schema", "lowest-cov")
Factory = Callable[[Any], Any]  # world -> navigator (only planned-map reads the world)
Record = dict[str, Any]


def navigators(
    sonar_model: str = "cone",
    rotation_factor: float | None = None,
    calibration: OdometryCalibration | None = None,
) -> dict[str, Factory]:
    """The navigators, each told the ring's physics as a user tells the daemon
    (``nav.sonar_model``): the sonar model of the run is a property of the robot, and so is
    ``rotation_factor`` (``nav.rotation_factor``: a spin calibration's result, or None) and
    ``calibration`` (every systematic error with its sd, as an earlier run learned them).
    ``planned-map`` is given the world as its map and its start as the initial pose, as
    ``pioneer-bridge run --map`` gives them (MCL against the map; issue 11)."""
    poses = params_for("p2dx").sonars
    cfg = NavigatorConfig(sonar_model=sonar_model)
    cfg = replace(cfg, heading_fix=replace(cfg.heading_fix, rotation_factor=rotation_factor))
    if calibration is not None:  # every systematic error, as a robot driven before learned it
        cfg = replace(cfg, heading_fix=calibration.config(cfg.heading_fix))
    raw = replace(cfg, heading_fix=replace(cfg.heading_fix, enabled=False, scale_fix=False))
    paper = replace(NavigatorConfig.paper(), sonar_model=sonar_model)
    return {
        "fused": lambda w: FusedNavigator(cfg, sonar_poses=poses),
        "fused-raw": lambda w: FusedNavigator(raw, sonar_poses=poses),
        "paper": lambda w: FusedNavigator(paper, sonar_poses=poses),
        "planned": lambda w: PlannedNavigator(cfg, sonar_poses=poses),
        "planned-raw": lambda w: PlannedNavigator(raw, sonar_poses=poses),
        "planned-map": lambda w: PlannedNavigator(
            cfg, sonar_poses=poses, map_data=w, initial_pose=w.start
        ),
        "priority": lambda w: PriorityNavigator(cfg, sonar_poses=poses),
        "schema": lambda w: SchemaNavigator(sonar_poses=poses),
        "lowest-cov": lambda w: LowestCovarianceNavigator(cfg, sonar_poses=poses),
    }


def record(ep: Episode, **keys: Any) -> Record:
    """One episode as plain numbers (the JSON rows)."""
    m = ep.metrics
    est, odo = ep.estimate_error, ep.odometry_error
    assert est is not None and odo is not None
    return {
        **keys,
        "outcome": ep.outcome,
        "success": m.success,
        "true_distance": m.final_goal_distance,
        "est_error": est.position,
        "est_heading_error": est.heading,
        "odom_error": odo.position,
        "odom_heading_error": odo.heading,
        "claimed_sigma": ep.claim.sigma if ep.claim is not None else None,
        "contacts": m.collisions,
        **{k: getattr(m, k) for k in KEYS},
    }


def _pct(xs: Sequence[float], q: float) -> float:
    """q-quantile (0..1), linear interpolation; nan for no data."""
    if not xs:
        return math.nan
    s = sorted(xs)
    k = q * (len(s) - 1)
    lo = math.floor(k)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


def summary(rows: Sequence[Record]) -> dict[str, Any]:
    """The figures of one cell: success, precision of reached, end-pose errors, contacts."""
    n = len(rows)
    reached = [r for r in rows if r["outcome"] == "reached"]
    unc = [r for r in rows if r["outcome"] == "reached_uncertain"]
    est = [r["est_error"] for r in rows]
    odo = [r["odom_error"] for r in rows]
    return {
        "runs": n,
        "success": sum(r["success"] for r in rows) / n if n else math.nan,
        "reached": len(reached),
        "reached_precision": (
            sum(r["success"] for r in reached) / len(reached) if reached else math.nan
        ),
        "uncertain": len(unc),
        "uncertain_true": sum(r["success"] for r in unc),
        "timeout": sum(r["outcome"] == "timeout" for r in rows),
        "est_error_p50": _pct(est, 0.5),
        "est_error_p90": _pct(est, 0.9),
        "est_error_p95": _pct(est, 0.95),
        "odom_error_p50": _pct(odo, 0.5),
        "odom_error_p90": _pct(odo, 0.9),
        "est_heading_p90_deg": math.degrees(_pct([r["est_heading_error"] for r in rows], 0.9)),
        "odom_heading_p90_deg": math.degrees(_pct([r["odom_heading_error"] for r in rows], 0.9)),
        "true_distance_p50": _pct([r["true_distance"] for r in rows], 0.5),
        "runs_with_contact": sum(r["contacts"] > 0 for r in rows),
        "contacts": sum(r["contacts"] for r in rows),
    }


def summarize(ms: Sequence[RunMetrics]) -> tuple[dict[str, float], dict[str, tuple[float, float]]]:
    ok = [m for m in ms if m.success] or list(ms)
    med = {k: statistics.median(getattr(m, k) for m in ok) for k in KEYS}
    spread = {k: (min(getattr(m, k) for m in ok), max(getattr(m, k) for m in ok)) for k in KEYS}
    return med, spread


def _fmt_cell(s: dict[str, Any]) -> str:
    prec = (
        "  -  " if math.isnan(s["reached_precision"]) else f"{100 * s['reached_precision']:4.0f}%"
    )
    return (
        f"{100 * s['success']:4.0f}% {prec} {s['reached']:3d}/{s['uncertain']:<3d}"
        f"{s['est_error_p50']:5.2f}/{s['est_error_p90']:<5.2f}"
        f"{s['odom_error_p50']:5.2f}/{s['odom_error_p90']:<5.2f}"
        f"{s['runs_with_contact']:3d} "
    )


def _prec(s: dict[str, Any]) -> str:
    p = s["reached_precision"]
    return "n/a" if math.isnan(p) else f"{100 * p:.0f} %"


CELL_HEAD = " succ  prec  R/unc  est p50/p90 odo p50/p90 cont "


def office(
    seeds: int,
    models: Sequence[str],
    max_time: float,
    plots: str | None,
    out: dict[str, Any],
    calibrate: str = "",
    suite: int = 17,
) -> bool:
    """Table I on the office world per sonar model (fused); True if every model met it.
    ``calibrate``: seed s's robot calibrated as the suites' run i = s is (warm-up goals in
    ``suite``'s classic worlds, with the suites' time limit, 2 x ``max_time``): the same
    calibration."""
    world = load_world("office")
    all_met = True
    out["office"] = {}
    for model in models:
        eps: list[Episode] = []
        factors: list[float | None] = []  # each seed's calibrated rotation factor
        t0 = time.perf_counter()
        for s in range(seeds):
            factor, cal = _calibrated(calibrate, world, model, suite, s, "realistic", 2 * max_time)
            factors.append(factor if cal is None else cal.rotation_factor)
            nav = navigators(model, factor, cal)["fused"](world)
            eps.append(
                run_episode(world, nav, seed=s, noise=True, max_time=max_time, sonar_model=model)
            )
        wall = time.perf_counter() - t0
        ms = [e.metrics for e in eps]
        print(
            f"\n== Office world, sonar model {model}, {seeds} seeds, sonar+odometry noise on"
            f"{_CALIBRATED.get(calibrate.partition(':')[0], '')}, fused ({wall:.1f} s wall) =="
        )
        print(
            " seed  ok  outcome            coll  safety_mm  speed_mm/s  smooth_deg  dist_m"
            "  time_s  true_m  est_err  odo_err"
        )
        for s, e in enumerate(eps):
            m = e.metrics
            assert e.estimate_error is not None and e.odometry_error is not None
            print(
                f" {s:4d}  {'y' if m.success else 'N'}   {e.outcome:<17}  {m.collisions:4d}"
                f"  {m.safety * 1e3:9.0f}  {m.avg_speed * 1e3:10.0f}  {m.smoothness:10.2f}"
                f"  {m.distance:6.2f}  {m.time:6.1f}  {m.final_goal_distance:6.2f}"
                f"  {e.estimate_error.position:7.2f}  {e.odometry_error.position:7.2f}"
            )
        succ = sum(m.success for m in ms)
        coll = sum(m.collisions for m in ms)
        med, spread = summarize(ms)
        rows = [record(e, seed=s, rotation_factor=factors[s]) for s, e in enumerate(eps)]
        sm = summary(rows)
        print(
            f"\nTable I ({model}), median [min-max] over the truly successful runs; success "
            f"{succ}/{seeds} (true pose within {TOL} m), collisions {coll}; reached "
            f"{sm['reached']} (precision {_prec(sm)}), uncertain "
            f"{sm['uncertain']}, timeout {sm['timeout']}; end-pose error p50/p90 estimate "
            f"{sm['est_error_p50']:.2f}/{sm['est_error_p90']:.2f} m, odometry "
            f"{sm['odom_error_p50']:.2f}/{sm['odom_error_p90']:.2f} m"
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
        all_met &= met
        print(f"targets met ({model}): {'YES' if met else 'NO'}")
        out["office"][model] = {
            "seeds": seeds,
            "wall_s": wall,
            "table_i_median": med,
            "table_i_spread": spread,
            "targets_met": met,
            "summary": sm,
            "runs": rows,
        }
        if plots and model == models[0]:
            from sim_firmware.lab.plots import plot_energy, plot_path, plot_states

            ok = sorted((e for e in eps if e.metrics.success), key=lambda e: e.metrics.time)
            best = ok[len(ok) // 2] if ok else eps[0]  # the median-time run
            plot_path(world, best, f"{plots}/fig10_path.png")
            plot_energy(best, f"{plots}/fig8_energy.png")
            plot_states(best, f"{plots}/fig9_states.png")
            print(f"figures 8-10 ({model}, median-time run, seed {best.seed}) written to {plots}/")
    return all_met


@lru_cache(maxsize=64)
def _world(family: str, seed: int) -> Any:
    from sim_firmware.lab.worldgen import generate_world

    return generate_world(seed, None, None, family=family)


_CALIBRATED = {
    "spin": " (spin-calibrated turns)",
    "truth": " (turns calibrated to the truth)",
    "learned": " (calibrated by warm-up goals)",
    "spin-learned": " (turns spin-calibrated, then warm-up goals)",
}
WARMUP_WORLD = 900  # the warm-up's world: this index of the suite's classic family


def _episode(world: Any, nav: Any, i: int, model: str, odometry: str, max_time: float) -> Episode:
    """A suite run of robot ``i`` (sonar and odometry noise on, the harness's rule)."""
    return run_episode(
        world,
        nav,
        seed=i,
        noise=True,
        max_time=max_time,
        record_diagnostics=False,
        sonar_model=model,
        odometry=ODOMETRY[odometry],
    )


def _spun(world: Any, i: int, model: str, odometry: str) -> float | None:
    """Robot ``i`` spun in place at ``world``'s start, as ``pioneer-bridge calibrate`` does
    it: its rotation factor, or None if the spin was refused (uncalibrated, as its user)."""
    try:
        return spin_calibration(
            world, seed=i, noise=True, sonar_model=model, odometry=ODOMETRY[odometry]
        ).factor
    except CalibrationError:
        return None


def learned_calibration(
    model: str,
    suite: int,
    i: int,
    odometry: str,
    max_time: float,
    goals: int = 1,
    spin: bool = False,
) -> OdometryCalibration:
    """What the robot of run ``i`` learns about its odometry on ``goals`` earlier goals: it
    drives the fused navigator, uncalibrated at first (``spin``: its turns calibrated by a
    spin in place first, as the README's set-up does it), to the goal of a classic world of
    the same suite (index ``WARMUP_WORLD + 30 k + i`` for goal k: no run's world), each goal
    starting from what the last one learned (``FusedNavigator.learned_odometry``), as the
    daemon keeps it (bridge/odometry_state.py); the last one's calibrates the run."""
    cal = None
    factor = (
        _spun(_world("classic", suite * 1000 + WARMUP_WORLD + i), i, model, odometry)
        if spin
        else None
    )
    for k in range(goals):
        world = _world("classic", suite * 1000 + WARMUP_WORLD + 30 * k + i)
        nav = navigators(model, factor, cal)["fused"](world)
        _episode(world, nav, i, model, odometry, max_time)
        cal = nav.learned_odometry()
    assert cal is not None, goals
    return cal


# The suites' odometry error (``--odometry``): which parts of the realistic model stay on. The
# emulator draws its systematic factors and walk samples the same way in every mode, so a
# world's run differs between modes only by the parts turned off (paired comparisons).
_REAL = OdometryNoise.realistic()
ODOMETRY: dict[str, OdometryNoise] = {
    "realistic": _REAL,
    "perfect": OdometryNoise(),
    "heading-perfect": replace(_REAL, rotation_scale=0.0, rotation_walk=0.0, drift=0.0),
    "no-rotation": replace(_REAL, rotation_scale=0.0, rotation_walk=0.0),
}

# part, family, model, nav, suite, i, max_time, odometry mode, calibration ("", spin, truth,
# [spin-]learned[:<goals>])
Job = tuple[str, str, str, str, int, int, float, str, str]


def _calibrated(
    calibrate: str, world: Any, model: str, suite: int, i: int, odometry: str, max_time: float
) -> tuple[float | None, OdometryCalibration | None]:
    """(rotation factor, calibration) robot ``i`` starts the run in ``world`` with
    (``--calibrate``; its warm-up goals, if any, in suite ``suite``'s classic worlds)."""
    how, _, goals = calibrate.partition(":")  # [spin-]learned[:<goals>]
    if how in ("learned", "spin-learned"):
        spin = how == "spin-learned"
        return None, learned_calibration(model, suite, i, odometry, max_time, int(goals or 1), spin)
    if calibrate == "truth":  # the emulator's own factor: a perfect calibration (a ceiling)
        return true_rotation_factor(world, seed=i, odometry=ODOMETRY[odometry]), None
    if calibrate:  # the run's own robot, spun in place at its start (a user's calibration)
        return _spun(world, i, model, odometry), None
    return None, None


def _suite_run(job: Job) -> Record:
    part, family, model, nav, suite, i, max_time, odometry, calibrate = job
    world = _world(family, suite * 1000 + i)
    factor, cal = _calibrated(calibrate, world, model, suite, i, odometry, max_time)
    ep = _episode(world, navigators(model, factor, cal)[nav](world), i, model, odometry, max_time)
    return record(
        ep,
        part=part,
        family=family,
        model=model,
        nav=nav,
        suite=suite,
        world=i,
        world_seed=suite * 1000 + i,
        shortest_path=world.shortest_path,
        rotation_factor=factor if cal is None else cal.rotation_factor,
    )


def suites(
    n: int,
    families: Sequence[str],
    models: Sequence[str],
    navs: Sequence[str],
    baselines: bool,
    parts: dict[str, Sequence[int]],
    max_time: float,
    jobs: int,
    out: dict[str, Any],
    odometry: str = "realistic",
    calibrate: str = "",
) -> None:
    work: list[Job] = []
    for part, seeds in parts.items():
        for fam in families:
            for model in models:
                names = list(navs) + (list(BASELINES) if baselines and model == "cone" else [])
                for nav in names:
                    for sd in seeds:
                        work += [
                            (part, fam, model, nav, sd, i, max_time, odometry, calibrate)
                            for i in range(n)
                        ]
    t0 = time.perf_counter()
    if jobs > 1:
        with ProcessPoolExecutor(jobs) as ex:
            rows = list(ex.map(_suite_run, work, chunksize=2))
    else:
        rows = [_suite_run(j) for j in work]
    wall = time.perf_counter() - t0
    seeds_txt = "; ".join(f"{p} suites {','.join(map(str, s))}" for p, s in parts.items())
    print(
        f"\n== Generated suites: {n} worlds per suite and family ({seeds_txt}), sonar noise on, "
        f"odometry {odometry}{_CALIBRATED.get(calibrate.partition(':')[0], '')}, "
        f"time limit {max_time:g} s, judged by the true pose; {len(rows)} runs, "
        f"{wall:.1f} s wall =="
    )
    print(
        "succ: true final position within 0.25 m of the goal; prec: truly within / reported "
        "'reached'; R/unc: runs ended 'reached' / 'reached_uncertain'; est, odo: end-pose "
        "position error (m) of the navigator's estimate and of raw odometry; cont: runs with "
        "contact. Baselines on cone only."
    )
    part_names = list(parts)
    head = f"{'family':<9}{'model':<9}{'navigator':<11}" + "".join(
        f"| {p:<{len(CELL_HEAD) - 1}}" for p in part_names
    )
    print(head)
    print(f"{'':<29}" + "".join(f"|{CELL_HEAD}" for _ in part_names))
    summ: list[Record] = []
    keyset = sorted(
        {(r["family"], r["model"], r["nav"]) for r in rows},
        key=lambda k: (
            list(families).index(k[0]),
            list(models).index(k[1]),
            list(navigators()).index(k[2]),
        ),
    )
    for fam in [*families, "all"]:
        for model in models:
            for nav in navigators():
                if fam != "all" and (fam, model, nav) not in keyset:
                    continue
                cells = []
                for part in part_names:
                    sel = [
                        r
                        for r in rows
                        if r["part"] == part
                        and r["model"] == model
                        and r["nav"] == nav
                        and (fam == "all" or r["family"] == fam)
                    ]
                    if not sel:
                        cells.append(f"| {'':<{len(CELL_HEAD) - 1}}")
                        continue
                    s = summary(sel)
                    summ.append({"part": part, "family": fam, "model": model, "nav": nav, **s})
                    cells.append("| " + _fmt_cell(s))
                if any(c.strip("| ") for c in cells):
                    print(f"{fam:<9}{model:<9}{nav:<11}" + "".join(cells))
    out["suites"] = {
        "worlds_per_suite": n,
        "parts": {p: list(s) for p, s in parts.items()},
        "families": list(families),
        "models": list(models),
        "max_time": max_time,
        "odometry": odometry,
        "calibrate": calibrate,
        "wall_s": wall,
        "summary": summ,
        "runs": rows,
    }


def _csv(v: str) -> list[str]:
    return [x.strip() for x in v.split(",") if x.strip()]


def _json_safe(o: Any) -> Any:
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _json_safe(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_json_safe(v) for v in o]
    return o


def main(argv: Sequence[str] | None = None) -> None:
    from sim_firmware.lab.harness import SONAR_MODELS
    from sim_firmware.lab.worldgen import FAMILIES

    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--seeds", type=int, default=20, help="office seeds (0: no office)")
    ap.add_argument("--office-models", default="cone,polaroid")
    ap.add_argument("--suite", type=int, default=20, help="worlds per suite (0: no suites)")
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--models", default=",".join(SONAR_MODELS))
    ap.add_argument("--navs", default="fused,paper", help="navigators on every sonar model")
    ap.add_argument("--no-baselines", action="store_true", help="skip the cone baselines")
    ap.add_argument("--dev", default="17", help="development suite seeds, comma separated")
    ap.add_argument("--held", default="59", help="held-out suite seeds (run with --held-out)")
    ap.add_argument("--held-out", action="store_true", help="also run the held-out part")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes for the suites")
    ap.add_argument("--max-time", type=float, default=120.0)
    ap.add_argument(
        "--odometry",
        choices=tuple(ODOMETRY),
        default="realistic",
        help="suites' odometry error (perfect: none; heading-perfect: distance errors only; "
        "no-rotation: no wheelbase error; sonar noise stays on)",
    )
    ap.add_argument(
        "--calibrate",
        nargs="?",
        const="spin",
        default="",
        choices=("spin", "truth", "learned", "spin-learned"),
        help="suites and office: spin each run's robot in place at its start first and give "
        "the navigators the measured rotation factor (nav.rotation_factor; "
        "control/calibration.py); 'truth': the emulator's own factor instead (a perfect "
        "calibration, for comparison); 'learned': every systematic odometry error as the robot "
        "learned it on one earlier goal in a classic world (learned_calibration); "
        "'spin-learned': the turns spun first, then that",
    )
    ap.add_argument(
        "--warmups",
        type=int,
        default=1,
        help="--calibrate learned: earlier goals the robot drove (each starting from the last)",
    )
    ap.add_argument("--json", default=None, help="write every figure (and every run) here")
    ap.add_argument("--plots", default=None, help="directory for Figs. 8-10 (needs matplotlib)")
    a = ap.parse_args(argv)
    if a.warmups < 1:
        ap.error("--warmups must be at least 1")
    out: dict[str, Any] = {"argv": list(sys.argv[1:] if argv is None else argv)}
    notes: list[str] = []

    def usable(models: Sequence[str]) -> list[str]:
        ok = []
        for m in models:
            if m not in SONAR_MODELS:
                ap.error(f"unknown sonar model {m!r} (expected {', '.join(SONAR_MODELS)})")
            if sonar_model_available(m):
                ok.append(m)
            else:
                notes.append(f"sonar model {m!r} skipped: this sim_firmware has no such model")
        return ok

    families = _csv(a.families)
    for f in families:
        if f not in FAMILIES:
            ap.error(f"unknown family {f!r} (expected {', '.join(FAMILIES)})")
    navs = []
    for nv in _csv(a.navs):
        if nv not in navigators():
            ap.error(f"unknown navigator {nv!r} (expected {', '.join(navigators())})")
        navs.append(nv)
    t0 = time.perf_counter()
    calibrate = (
        f"{a.calibrate}:{a.warmups}"
        if a.calibrate.endswith("learned") and a.warmups > 1
        else a.calibrate
    )
    if a.seeds > 0:
        office(
            a.seeds,
            usable(_csv(a.office_models)),
            a.max_time,
            a.plots,
            out,
            calibrate,
            int(_csv(a.dev)[0]),
        )
    if a.suite > 0:
        parts: dict[str, Sequence[int]] = {"development": [int(v) for v in _csv(a.dev)]}
        if a.held_out:
            parts["held out"] = [int(v) for v in _csv(a.held)]
        suites(
            a.suite,
            families,
            usable(_csv(a.models)),
            navs,
            not a.no_baselines,
            parts,
            a.max_time * 2,
            a.jobs,
            out,
            odometry=a.odometry,
            calibrate=calibrate,
        )
    out["notes"] = notes
    out["wall_s"] = time.perf_counter() - t0
    for note in dict.fromkeys(notes):
        print(f"note: {note}")
    if a.json:
        with open(a.json, "w", encoding="utf-8") as fh:
            json.dump(_json_safe(out), fh, indent=1)
        print(f"figures written to {a.json}")


if __name__ == "__main__":
    main()
