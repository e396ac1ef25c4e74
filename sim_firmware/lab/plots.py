"""Figures 8-10 of the paper and a Table I printer (matplotlib imported lazily; optional)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from .harness import Episode
from .metrics import HIGHER_IS_BETTER, PAPER_TABLE_I

_UNITS = {
    "safety": ("mm", 1000.0),
    "avg_speed": ("mm/s", 1000.0),
    "smoothness": ("deg", 1.0),
    "distance": ("m", 1.0),
    "time": ("s", 1.0),
}
_LABELS = {
    "safety": "Safety",
    "avg_speed": "Average Linear Speed",
    "smoothness": "Smoothness",
    "distance": "Traveled Distance",
    "time": "Elapsed time",
}


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_path(
    world: Any,
    episode: Episode,
    path: str,
    *,
    mark_every: float = 5.0,
    goal: tuple[float, float] | None = None,
    goal_radius: float = 0.25,
    robot_radius: float = 0.25,
    grid: tuple[Any, float, float, float] | None = None,
    plans: Sequence[Sequence[Sequence[float]]] = (),
    map_name: str | None = None,
) -> None:
    """Fig. 10: walls (if a world is given), the path, a robot disc every ``mark_every`` s, start
    and goal. The true path is drawn when the trace has one, else the odometry alone. Planned
    mode adds the navigator's occupancy grid (``grid`` = (uint8 cells as in ``<p>/map``,
    origin x, origin y, resolution)) under the walls and its planned paths (``plans``: the
    first dashed, later replans dotted)."""
    plt = _plt()
    from matplotlib.lines import Line2D

    fig, ax = plt.subplots(figsize=(8, 6))
    handles = []
    if grid is not None:
        import numpy as np

        cells, gx, gy, res = grid
        h, w = cells.shape
        occ = np.ma.masked_equal(np.asarray(cells), 255)  # 255: never observed
        ax.imshow(
            occ, origin="lower", cmap="Greys", vmin=0, vmax=100, alpha=0.55,
            extent=(gx, gx + w * res, gy, gy + h * res), interpolation="nearest",
        )  # fmt: skip
        handles.append(
            Line2D([], [], marker="s", color="grey", ls="", ms=8, label="occupancy grid (<p>/map)")
        )
    if world is not None:
        for x1, y1, x2, y2 in world.segments:
            ax.plot([x1, x2], [y1, y2], "k-", lw=1.5)
        if map_name:
            handles.append(Line2D([], [], color="k", lw=1.5, label=f"map {map_name} (LINES)"))
    for k, pts in enumerate(plans):
        if len(pts) >= 2:
            style = "--" if k == 0 else ":"
            ax.plot([p[0] for p in pts], [p[1] for p in pts], style, color="tab:orange", lw=1.2)
    if plans:
        handles.append(
            Line2D(
                [], [], color="tab:orange", ls="--", label="planned path (<p>/path; replans dotted)"
            )
        )
    tr = episode.trace
    odo = tr.odom_pose
    poses = tr.true_pose or odo
    xs = [p[0] for p in poses]
    ys = [p[1] for p in poses]
    if tr.true_pose:
        (h,) = ax.plot(xs, ys, "b-", lw=1, label="true path (emulator)")
        handles.append(h)
    if odo:
        (h,) = ax.plot([p[0] for p in odo], [p[1] for p in odo], "c:", lw=1, label="odometry")
        handles.append(h)
    next_t = 0.0
    for t, (x, y, th) in zip(tr.t, poses, strict=False):
        if t + 1e-9 >= next_t:
            ax.add_patch(plt.Circle((x, y), robot_radius, fill=False, color="tab:blue", lw=0.8))
            ax.plot(
                [x, x + robot_radius * math.cos(th)],
                [y, y + robot_radius * math.sin(th)],
                "b-",
                lw=0.8,
            )
            next_t += mark_every
    handles.append(
        Line2D(
            [],
            [],
            marker="o",
            ls="",
            mfc="none",
            mec="tab:blue",
            ms=10,
            label=f"robot every {mark_every:g} s (disc, line = heading)",
        )
    )
    g = goal if goal is not None else (world.goal if world is not None else None)
    if g is not None:
        ax.add_patch(plt.Circle(g, goal_radius, fill=False, color="red", ls="--"))
        ax.plot(*g, "r*", ms=12)
        handles.append(
            Line2D(
                [],
                [],
                marker="*",
                color="red",
                ls="--",
                ms=10,
                label=f"goal, circle = {goal_radius:g} m tolerance",
            )
        )
    if xs:
        ax.plot(xs[0], ys[0], "go", ms=8)
        handles.append(Line2D([], [], marker="o", color="green", ls="", ms=8, label="start"))
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(handles=handles, loc="best", fontsize=8)
    ax.set_title(f"Fig. 10: {episode.world_name} seed {episode.seed}, robot path")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_energy(episode: Episode, path: str) -> None:
    """Fig. 8: system energy V (eq. 9) with phase-change needles underneath."""
    plt = _plt()
    tr = episode.trace
    t = tr.t[: len(tr.diag)]
    fig, (a1, a2) = plt.subplots(
        2, 1, figsize=(8, 4), sharex=True, gridspec_kw={"height_ratios": [3, 1]}
    )
    a1.plot(t, [d.system_energy for d in tr.diag], "k-", lw=1)
    a1.set_ylabel("system energy V\n(eq. 9, arbitrary units)")
    a1.set_title(f"Fig. 8: system energy and phase changes ({episode.world_name})")
    for ti, d in zip(t, tr.diag, strict=True):
        if d.phase_change:
            a2.vlines(ti, 0, 1, color="k", lw=0.8)
    a2.set_yticks([])
    a2.set_xlabel("time since the goal was set (s)")
    a2.set_ylabel("phase\nchange")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_states(episode: Episode, path: str) -> None:
    """Fig. 9: state S_i (1 active, 0 inactive) of every controller over time."""
    plt = _plt()
    tr = episode.trace
    t = tr.t[: len(tr.diag)]
    names = list(tr.diag[0].controllers) if tr.diag else []
    fig, axs = plt.subplots(
        len(names), 1, figsize=(8, 1.1 * len(names) + 0.9), sharex=True, squeeze=False
    )
    col = axs[:, 0]
    for ax, n in zip(col, names, strict=True):
        ax.step(t, [1 if d.controllers[n].active else 0 for d in tr.diag], "k-", where="post")
        ax.set_ylim(-0.2, 1.2)
        ax.set_yticks([0, 1])
        ax.set_ylabel(n, rotation=0, labelpad=20)
    col[0].set_title(
        f"Fig. 9: controller states S_i (1 = active, 0 = inactive), {episode.world_name}"
    )
    col[-1].set_xlabel("time since the goal was set (s)")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def format_table_i(
    ours: Mapping[str, float], spread: Mapping[str, tuple[float, float]] | None = None
) -> str:
    """Table I with our value (and optional (lo, hi) spread) beside the paper's."""
    rows = [f"{'Index':<22}{'Ours':>22}{'Paper':>12}{'Ideal':>10}  ok"]
    for k in ("safety", "avg_speed", "smoothness", "distance", "time"):
        unit, s = _UNITS[k]
        paper, ideal = PAPER_TABLE_I[k]
        v = ours[k]
        ok = v >= paper if HIGHER_IS_BETTER[k] else v <= paper
        cell = f"{v * s:.2f}"
        if spread is not None:
            lo, hi = spread[k]
            cell += f" [{lo * s:.2f}-{hi * s:.2f}]"
        rows.append(
            f"{_LABELS[k]:<22}{cell:>22}{paper * s:>9.2f} {unit:<4}{ideal * s:>7.2f}"
            f"  {'yes' if ok else 'NO'}"
        )
    return "\n".join(rows)
