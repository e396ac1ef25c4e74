"""The compiled install against the pure one: the control step, same source, both builds.

    python -m bench.compiled [--quick] [--steps N] [--rounds R]

``HATCH_BUILD_HOOK_ENABLE_MYPYC=1 HATCH_BUILD_CLEAN_HOOKS_AFTER=1 pip install .`` compiles
``control/`` with mypyc (the pyproject's build hook, docs/compiled.md); this builds that wheel
from a copy of the sources into a temporary directory (about 90 s, needs a C compiler and the
Python headers), unpacks it beside a copy of ``bench/``, checks that the compiled navigator's
outputs are bit-identical to the pure one's (``bench.step_digest``: u, w, pose and covariance
of every step of two office runs), then runs ``bench.control_duty`` and ``bench.bench_control``'s
step figure in the repository and in the copy, alternately (``--rounds`` times each), and prints
each figure side by side with the ratio of the medians. Nothing in the repository is compiled
or changed; the build is deleted at the end.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

from .figures import JSON_TAG, Figure, emit
from .machine import base_parser, print_header

ROOT = Path(__file__).resolve().parent.parent
OFFICE = "control.step.office"
KEYS = {
    OFFICE: "back to back on the office sweeps (bench_control, 20000 steps)",
    "control.step.hot": "back to back",
    "control.step.50hz": "one per 20 ms",
    "control.step.10hz": "one per 100 ms (the daemon's pace)",
    "control.step.evicted": "after reading 16 MB (caches evicted)",
}


SOURCES = ("pyproject.toml", "README.md", "protocol", "sim_firmware", "control", "bridge")


def compiled_copy(dest: Path) -> float:
    """Build the compiled wheel from a copy of the sources (the mypyc hook moves the project's
    pyproject.toml aside while it runs) and unpack it, with ``bench/``, in ``dest/built``;
    returns the build seconds."""
    src, wheels = dest / "src", dest / "wheel"
    skip = shutil.ignore_patterns("__pycache__", "*.so", "build")
    src.mkdir()
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=skip)
        else:
            shutil.copy2(ROOT / name, src / name)
    t0 = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(wheels), str(src)],
        env={**os.environ, "HATCH_BUILD_HOOK_ENABLE_MYPYC": "1"},
        capture_output=True,
        text=True,
        check=False,
    )
    took = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"compiled build failed:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}")
    (whl,) = wheels.glob("*.whl")
    built = dest / "built"
    with zipfile.ZipFile(whl) as z:
        z.extractall(built)
    if not list((built / "control").glob("navigator.*.so")):
        raise RuntimeError("the compiled wheel holds no control/navigator extension")
    shutil.copytree(ROOT / "bench", built / "bench", ignore=skip)
    return took


def python_in(cwd: Path, *args: str) -> str:
    """stdout of ``python *args`` run in ``cwd``: ``-m`` and ``-c`` put ``cwd`` first on the
    path, so the build found there (the source tree or the unpacked wheel) is the one timed."""
    r = subprocess.run([sys.executable, *args], cwd=cwd, capture_output=True, text=True, check=True)
    return r.stdout


def digest(cwd: Path) -> str:
    """``bench.step_digest`` of the build in ``cwd``."""
    return python_in(cwd, "-m", "bench.step_digest").strip()


def duty(cwd: Path, steps: int) -> dict[str, float]:
    """One ``bench.control_duty`` run in ``cwd``: figure key -> median (us)."""
    out: dict[str, float] = {}
    for line in python_in(cwd, "-m", "bench.control_duty", "--steps", str(steps)).splitlines():
        if line.startswith(JSON_TAG):
            d = json.loads(line[len(JSON_TAG) :])
            if d.get("key") in KEYS and d.get("stats"):
                out[d["key"]] = d["stats"]["median"]
    return out


def office_step(cwd: Path) -> float:
    """``bench.bench_control``'s step figure in ``cwd``: median us of 20000 back-to-back steps
    on the recorded office sweeps."""
    code = "from bench.bench_control import bench_step; print(bench_step(20000)[0])"
    return float(python_in(cwd, "-c", code).strip().splitlines()[-1])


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
        built = Path(tmp) / "built"
        print(f"compiled wheel (mypyc, control/): built in {build:.0f} s")
        pure_d, comp_d = digest(ROOT), digest(built)
        same = pure_d == comp_d
        print(f"step outputs, pure vs compiled: {'bit-identical' if same else 'DIFFER'} ({pure_d})")
        if not same:
            print(f"  compiled: {comp_d}")
            return 1
        runs: dict[str, list[dict[str, float]]] = {"pure": [], "compiled": []}
        for _ in range(rounds):  # alternate, so drift in the machine's load hits both alike
            for name, tree in (("pure", ROOT), ("compiled", built)):
                figures = duty(tree, steps)
                figures[OFFICE] = office_step(tree)
                runs[name].append(figures)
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
