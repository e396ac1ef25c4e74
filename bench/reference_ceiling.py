"""What right building references would be worth: bench.table1 with the references snapped to
the world's true wall directions (a lab diagnostic for issue 10; nothing onboard changes).

    python -m bench.reference_ceiling --references first|all [bench.table1 options]

The heading corrector (control/localization.py) learns building directions from its wall fits
and holds the heading to them; a reference inherits the heading error of the moment its fits
were taken (the wheelbase error over the start turn, docs/localization.md). Here, the moment a
reference is set (``--references first``: only the first one; ``all``: every one), its
direction is replaced by the nearest true direction, modulo the building grid, among the
world's segments at least ``MIN_WALL`` long (walls, not the boxes of a clutter hall). Its
variance, the fixes, the filter and everything else stay as they are, so the difference to a
plain ``bench.table1`` run of the same options is what the reference errors cost.

This reaches into two private functions for the run (``HeadingCorrector._candidate`` and the
harness's ``_sim_robot``), in this process and in the worker processes it forks; the patches
are undone on exit. Figures: control/README, eighteenth round.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import sim_firmware.lab.harness as harness
from control import localization

from . import table1

MIN_WALL = 1.0  # m: shorter segments are furniture, not the building's walls
MODES = ("first", "all")


def wall_directions(segments: Any, min_length: float = MIN_WALL) -> list[float]:
    """Directions (rad) of the segments at least ``min_length`` long."""
    return [
        math.atan2(y1 - y0, x1 - x0)
        for x0, y0, x1, y1 in (tuple(map(float, s)) for s in segments)
        if math.hypot(x1 - x0, y1 - y0) >= min_length
    ]


def snap(beta: float, directions: Sequence[float], grid: float) -> float:
    """``beta`` moved to the nearest of ``directions`` modulo ``grid`` (unchanged if none)."""
    if not directions:
        return beta
    e = min((localization._wrap_grid(beta - d, grid) for d in directions), key=abs)
    return beta - e


@contextmanager
def snapped_references(mode: str) -> Iterator[None]:
    """While active, each episode's references (``mode``: first or all) are set true."""
    if mode not in MODES:
        raise ValueError(f"references {mode!r}: expected one of {MODES}")
    walls: list[float] = []
    sim_robot, candidate = harness._sim_robot, localization.HeadingCorrector._candidate

    def robot(world: Any, *a: Any, **k: Any) -> Any:
        walls[:] = wall_directions(world.segments)
        return sim_robot(world, *a, **k)

    def cand(self: localization.HeadingCorrector, *a: Any, **k: Any) -> None:
        n, held = self.references, {id(d) for d in self.dirs if d.established}
        candidate(self, *a, **k)
        if self.references == n or (mode == "first" and n > 0):
            return
        for d in self.dirs:
            if d.established and id(d) not in held:
                d.beta = snap(d.beta, walls, self.cfg.grid)

    harness._sim_robot = robot
    localization.HeadingCorrector._candidate = cand  # type: ignore[method-assign]
    try:
        yield
    finally:
        harness._sim_robot = sim_robot
        localization.HeadingCorrector._candidate = candidate  # type: ignore[method-assign]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], add_help=False)
    p.add_argument("--references", choices=MODES, required=True)
    a, rest = p.parse_known_args(argv)
    if multiprocessing.get_start_method() != "fork":
        rest += ["--jobs", "1"]  # the patches live in this process; workers must be forks
    print(f"== references snapped to the true wall directions: {a.references}")
    with snapped_references(a.references):
        table1.main(rest)


if __name__ == "__main__":
    main()
