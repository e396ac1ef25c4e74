"""Bench figures: summary statistics, the `Figure` record and its BENCH-JSON line (read back
by `bench.run_all`)."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

JSON_TAG = "BENCH-JSON "


@dataclass(frozen=True)
class Stats:
    n: int
    min: float
    median: float
    p99: float
    max: float

    @classmethod
    def of(cls, values: Sequence[float] | np.ndarray) -> Stats:
        a = np.asarray(values, dtype=float)
        a = a[np.isfinite(a)]
        if a.size == 0:
            nan = math.nan
            return cls(0, nan, nan, nan, nan)
        return cls(
            int(a.size),
            float(a.min()),
            float(np.median(a)),
            float(np.percentile(a, 99)),
            float(a.max()),
        )

    def scaled(self, k: float) -> Stats:
        return Stats(self.n, self.min * k, self.median * k, self.p99 * k, self.max * k)

    def fmt(self, unit: str = "", digits: int = 3) -> str:
        def f(x: float) -> str:
            return "nan" if math.isnan(x) else f"{x:.{digits}g}"

        u = f" {unit}" if unit else ""
        return (
            f"min {f(self.min)} / med {f(self.median)} / p99 {f(self.p99)} / max {f(self.max)}"
            f"{u} (n={self.n})"
        )


@dataclass
class Figure:
    """One row of the bench table. `stats` in `unit`; `met` None when there is no target."""

    key: str  # stable id, e.g. "latency.daemon"
    name: str
    unit: str = ""
    stats: Stats | None = None
    value: float | None = None  # scalar figures (a share, a count)
    target: str = ""
    met: bool | None = None
    note: str = ""

    def line(self) -> str:
        body = self.stats.fmt(self.unit) if self.stats else _scalar(self.value, self.unit)
        verdict = {True: "MET", False: "MISSED", None: ""}[self.met]
        tgt = f"  [target {self.target}: {verdict}]" if self.target else ""
        note = f"  ({self.note})" if self.note else ""
        return f"{self.name}: {body}{tgt}{note}"


def _scalar(v: float | None, unit: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:.4g} {unit}".rstrip()


_VARIANT: list[str] = []  # (key suffix, name suffix) of this run, set by set_variant()


def set_variant(nice: int) -> None:
    """Tag every figure of this run (e.g. robot processes at a different niceness)."""
    _VARIANT[:] = [f".nice{nice}", f" [nice {nice}]"] if nice else []


def emit(fig: Figure) -> None:
    """Print the human line and the JSON line run_all collects."""
    if _VARIANT:
        fig = Figure(**{**asdict(fig), "stats": fig.stats})
        fig.key += _VARIANT[0]
        fig.name += _VARIANT[1]
    print(fig.line(), flush=True)
    d = asdict(fig)
    print(JSON_TAG + json.dumps(d, allow_nan=True), flush=True)


def parse_figures(text: str) -> list[Figure]:
    out: list[Figure] = []
    for line in text.splitlines():
        if not line.startswith(JSON_TAG):
            continue
        d = json.loads(line[len(JSON_TAG) :])
        if "key" not in d:
            continue  # the machine line
        st = d.pop("stats", None)
        out.append(Figure(stats=Stats(**st) if st else None, **d))
    return out
