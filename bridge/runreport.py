"""One run's telemetry, as `pioneer-bridge demo` (live Zenoh samples) and `pioneer-bridge plot
RUN.mcap` (a recording) collect it: a ``Recording`` holds the daemon's own messages
(``add(key, raw_json)``) and, when the run came from the emulator, its ground-truth path.

Turning it into Table I and Figs. 8-10 is the lab's job (sim_firmware/lab/runreport.py,
``report``): it prints Table I beside the paper's and writes ``table_i.txt``; with matplotlib
installed (the ``[plot]`` extra) it also writes the figures, and without it says how to get them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .messages import MapMsg, Nav, Odom, PathMsg, Sonar, Status

PLOT_HINT = "pip install 'pioneer-bridge[plot]' (matplotlib) for Figs. 8-10"


@dataclass
class CtrlState:
    active: bool


@dataclass
class DiagView:
    """What lab/plots.py reads from a diagnostics record, rebuilt from the `nav` messages."""

    system_energy: float
    phase_change: bool
    controllers: dict[str, CtrlState]


@dataclass
class Recording:
    odom: list[Odom] = field(default_factory=list)
    sonar: list[tuple[float, list[float]]] = field(default_factory=list)  # (t, ranges)
    nav: list[Nav] = field(default_factory=list)
    status: Status | None = None
    truth: list[tuple[float, float, float, float]] = field(default_factory=list)  # t x y theta
    paths: list[PathMsg] = field(default_factory=list)  # planned mode: <p>/path, on change
    grid: MapMsg | None = None  # planned mode: the newest <p>/map

    def add(self, key: str, raw: bytes) -> None:
        if key == "odom":
            self.odom.append(Odom.model_validate_json(raw))
        elif key == "sonar":
            s = Sonar.model_validate_json(raw)
            self.sonar.append((s.t, list(s.ranges)))
        elif key == "nav":
            self.nav.append(Nav.model_validate_json(raw))
        elif key == "status":
            self.status = Status.model_validate_json(raw)
        elif key == "path":
            self.paths.append(PathMsg.model_validate_json(raw))
        elif key == "map":
            self.grid = MapMsg.model_validate_json(raw)

    def plans(self, goal_id: str | None) -> list[list[list[float]]]:
        """The planned paths sent for ``goal_id`` (any goal if None), in order."""
        return [
            p.points for p in self.paths if p.points and (goal_id is None or p.goal_id == goal_id)
        ]

    def clear_telemetry(self) -> None:
        self.odom.clear()
        self.sonar.clear()

    def goal_run(self) -> tuple[float, float, tuple[float, float] | None, str]:
        """(t0, t1, goal xy, outcome) of the last goal in the recording (whole run if none)."""
        with_goal = [n for n in self.nav if n.goal is not None]
        if not with_goal:
            t0 = self.odom[0].t if self.odom else 0.0
            t1 = self.odom[-1].t if self.odom else 0.0
            return t0, t1, None, ""
        gid = with_goal[-1].goal.id  # type: ignore[union-attr]
        mine = [n for n in with_goal if n.goal is not None and n.goal.id == gid]
        g = mine[0].goal
        assert g is not None
        t0 = mine[0].t - (mine[0].elapsed or 0.0)
        ends = [n for n in self.nav if n.last_result is not None and n.last_result.id == gid]
        t1 = ends[0].last_result.t if ends else mine[-1].t  # type: ignore[union-attr]
        outcome = ends[0].last_result.outcome if ends else ""  # type: ignore[union-attr]
        return t0, t1, (g.x, g.y), outcome
