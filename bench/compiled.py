"""Would a compiled core pay? The control step, pure Python vs compiled by mypyc, same source.

    python -m bench.compiled [--quick] [--steps N] [--rounds R]

Issue 13 asks to cut the cold control step with tables, fewer allocations, "or a compiled core
if one clearly pays". mypyc (shipped with mypy, a dev dependency) compiles the type-annotated
modules as they are, so there is no second implementation to keep in step. This copies
``protocol/``, ``control/``, ``sim_firmware/`` and ``bench/`` to a temporary directory,
compiles ``control/`` there (about 90 s, needs a C compiler and the Python headers), then runs
``bench.control_duty`` in the repository and in the copy, alternately (``--rounds`` times each),
and prints each figure side by side with the ratio of the medians. Nothing in the repository is
compiled or changed; the compiled copy is deleted at the end.
"""

from __future__ import annotations

import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .figures import JSON_TAG, Figure, emit
from .machine import base_parser, print_header

ROOT = Path(__file__).resolve().parent.parent
TREES = ("protocol", "control", "sim_firmware", "bench")
KEYS = {
    "control.step.hot": "back to back",
    "control.step.50hz": "one per 20 ms",
    "control.step.10hz": "one per 100 ms (the daemon's pace)",
    "control.step.evicted": "after reading 16 MB (caches evicted)",
}


def compiled_copy(dest: Path) -> float:
    """Copy the sources to ``dest`` and compile ``control/`` there; returns the build seconds."""
    skip = shutil.ignore_patterns("__pycache__", "*.so", "build")
    for name in TREES:
        shutil.copytree(ROOT / name, dest / name, ignore=skip)
    t0 = time.perf_counter()
    # no pyproject.toml in dest: mypyc type-checks with mypy's defaults, then builds in place
    r = subprocess.run(
        [sys.executable, "-m", "mypyc", "control/"],
        cwd=dest,
        capture_output=True,
        text=True,
        check=False,
    )
    if r.returncode != 0:
        raise RuntimeError(f"mypyc failed:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}")
    if not list((dest / "control").glob("navigator.*.so")):
        raise RuntimeError("mypyc built no control/navigator extension")
    return time.perf_counter() - t0


def duty(cwd: Path, steps: int) -> dict[str, float]:
    """One ``bench.control_duty`` run in ``cwd``: figure key -> median (us)."""
    r = subprocess.run(
        [sys.executable, "-m", "bench.control_duty", "--steps", str(steps)],
        cwd=cwd,
        capture_output=True,
        text=True,
        check=True,
    )
    out: dict[str, float] = {}
    for line in r.stdout.splitlines():
        if line.startswith(JSON_TAG):
            d = json.loads(line[len(JSON_TAG) :])
            if d.get("key") in KEYS and d.get("stats"):
                out[d["key"]] = d["stats"]["median"]
    return out


def main(argv: list[str] | None = None) -> int:
    p = base_parser(__doc__)
    p.add_argument("--steps", type=int, default=None, help="steps per mode (default 300)")
    p.add_argument("--rounds", type=int, default=None, help="runs of each build (default 2)")
    a = p.parse_args(argv)
    steps = a.steps or (60 if a.quick else 300)
    rounds = a.rounds or (1 if a.quick else 2)
    print_header(f"control step, pure Python vs mypyc, {steps} steps per mode, {rounds} round(s)")
    with tempfile.TemporaryDirectory(prefix="pioneer-compiled-") as tmp:
        build = compiled_copy(Path(tmp))
        print(f"mypyc build of control/: {build:.0f} s")
        runs: dict[str, list[dict[str, float]]] = {"pure": [], "compiled": []}
        for _ in range(rounds):  # alternate, so drift in the machine's load hits both alike
            runs["pure"].append(duty(ROOT, steps))
            runs["compiled"].append(duty(Path(tmp), steps))
    for key, what in KEYS.items():
        pure = statistics.median(r[key] for r in runs["pure"])
        comp = statistics.median(r[key] for r in runs["compiled"])
        emit(
            Figure(
                f"compiled.{key.removeprefix('control.step.')}",
                f"control step {what}: pure {pure:.0f} us, compiled {comp:.0f} us",
                "x",
                value=pure / comp,
                note=f"ratio of medians over {rounds} run(s) each",
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
