"""Table I and Figs. 8-10 from a run's recording (the demo's live taps or an MCAP file read
back): the lab side of ``bridge/runreport.py`` (which keeps the recording types the daemon's
recorder fills). Imports the lab (harness, metrics, plots, worlds) and, when present, matplotlib.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

from bridge.runreport import PLOT_HINT, CtrlState, DiagView, Recording


def _moving(path: list[tuple[float, float, float, float]]) -> list[tuple[float, ...]]:
    """The part of a path from the first to the last motion (the run itself)."""
    moved = [
        k
        for k in range(1, len(path))
        if abs(path[k][1] - path[k - 1][1]) + abs(path[k][2] - path[k - 1][2]) > 1e-4
    ]
    return list(path[moved[0] - 1 : moved[-1] + 1]) if moved else []


def have_matplotlib() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def report(
    rec: Recording,
    out: Path,
    *,
    world_name: str | None = None,
    seed: int = 0,
    sonars: tuple[int, ...] | None = None,
    say: Any = print,
    map_name: str | None = None,
) -> tuple[str, list[str]]:
    """Print Table I (ground truth if recorded, else odometry) and write the files into ``out``.
    Returns (outcome, files written)."""
    from control.perception import PAPER_SONARS
    from sim_firmware.lab.harness import Episode, Trace
    from sim_firmware.lab.metrics import compute_metrics

    idx = sonars if sonars is not None else PAPER_SONARS
    out.mkdir(parents=True, exist_ok=True)
    t0, t1, goal, outcome = rec.goal_run()
    odo = [o for o in rec.odom if t0 <= o.t <= t1 + 1e-9] or rec.odom
    if len(odo) < 2:
        raise ValueError("the recording holds fewer than two odometry samples")
    mins = [min(r[i] for i in idx if i < len(r)) for t, r in rec.sonar if t0 <= t <= t1 + 1e-9]
    mins = mins or [math.inf]
    success = outcome in ("reached", "reached_uncertain")
    gx, gy = goal if goal is not None else (odo[-1].x, odo[-1].y)
    odo_metrics = compute_metrics(
        [o.t - odo[0].t for o in odo],
        [(o.x, o.y, o.theta) for o in odo],
        mins,
        success=success,
        final_goal_distance=math.hypot(odo[-1].x - gx, odo[-1].y - gy),
    )
    true = _moving(rec.truth)
    metrics, source = odo_metrics, "the daemon's odometry (no ground truth recorded)"
    if len(true) >= 2:
        metrics = compute_metrics(
            [p[0] for p in true],
            [(x, y, th) for _, x, y, th in true],
            mins,
            success=success,
            final_goal_distance=math.hypot(true[-1][1] - gx, true[-1][2] - gy),
        )
        source = "emulator ground-truth path"
    from sim_firmware.lab.plots import format_table_i

    m, o = metrics.as_dict(), odo_metrics.as_dict()
    table = format_table_i(m)
    odo_line = (
        f"as the daemon's odometry saw it: distance {o['distance']:.2f} m, time {o['time']:.2f} s,"
        f" average speed {1000 * o['avg_speed']:.0f} mm/s, smoothness {o['smoothness']:.2f} deg"
    )
    say()
    say(f"Table I (ours: {source} + sonar; paper: Freire et al. 2004)")
    say(table)
    say(odo_line)
    st = rec.status
    if st is not None:
        say(
            f"loop {st.loop.rate_hz:.1f} Hz (target {st.loop.target_hz:g}), "
            f"{st.loop.overruns} overruns, {st.loop.late_sips} late SIPs, "
            f"{st.errors.link_losses} link losses"
        )
    gid = next((n.goal.id for n in reversed(rec.nav) if n.goal is not None), None)
    plans = rec.plans(gid)
    grid = None
    if rec.grid is not None:
        from bridge.maptelemetry import decode_grid

        g = rec.grid
        grid = (decode_grid(g), g.origin_x, g.origin_y, g.resolution)
    if plans:
        first = plans[0]
        length = sum(math.dist(a, b) for a, b in itertools.pairwise(first))
        say(f"planned navigation: {len(plans)} path(s) for the goal, the first {length:.2f} m")
    if rec.grid is not None:
        g = rec.grid
        say(f"occupancy grid ({g.source}): {g.width} x {g.height} cells of {g.resolution:g} m")
    (out / "table_i.txt").write_text(f"{table}\n{odo_line}\noutcome: {outcome or '-'}\n")
    files = ["table_i.txt"]
    if not have_matplotlib():
        say(f"no figures: matplotlib is not installed; {PLOT_HINT}")
        return outcome, files
    from sim_firmware.lab.plots import plot_energy, plot_path, plot_states

    world = None
    if world_name is not None:
        from sim_firmware.world import load_world

        world = load_world(world_name)
    nav = [n for n in rec.nav if n.controllers and t0 <= n.t <= t1 + 1e-9]
    diag = [
        DiagView(
            n.system_energy or 0.0,
            n.phase_change,
            {c.name: CtrlState(c.active) for c in n.controllers},
        )
        for n in nav
    ]
    if true:
        path_tr = Trace(
            t=[p[0] - true[0][0] for p in true],
            true_pose=[(x, y, th) for _, x, y, th in true],
            odom_pose=[(o.x, o.y, o.theta) for o in odo],
        )
    else:
        path_tr = Trace(
            t=[o.t - odo[0].t for o in odo],
            true_pose=[],
            odom_pose=[(o.x, o.y, o.theta) for o in odo],
        )
    name = world_name or "recording"
    plot_path(
        world,
        Episode(metrics, path_tr, name, seed),
        str(out / "fig10_path.png"),
        goal=goal,
        grid=grid,
        plans=plans,
        map_name=map_name,
    )
    files.append("fig10_path.png")
    if diag:
        diag_tr = Trace(t=[n.t - t0 for n in nav], diag=list(diag))
        ep_diag = Episode(metrics, diag_tr, name, seed)
        plot_energy(ep_diag, str(out / "fig8_energy.png"))
        plot_states(ep_diag, str(out / "fig9_states.png"))
        files += ["fig8_energy.png", "fig9_states.png"]
    return outcome, files
