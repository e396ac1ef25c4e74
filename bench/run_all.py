"""Run every bench script and print one table (markdown), with noise across repeats.

    python -m bench.run_all [--quick] [--repeat N] [--only a,b] [--skip a,b] [--once a,b]
                            [--duration S] [--loop-duration S] [--fleet-duration S]
                            [--readme bench/README.md] [--json out.json]

Each script runs in its own process, one after another (never two at once), `--repeat` times
(interleaved: all scripts, then all again). For every figure the table shows the median of the
per-run medians (or values) and, over repeats, the min..max of those medians: the noise.
Scripts that print no BENCH-JSON lines (e.g. bench_protocol) are shown verbatim after the table.
`--readme` rewrites the part of that file between the bench-table markers.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .figures import JSON_TAG, Figure, Stats, parse_figures
from .machine import machine_info, machine_line
from .procs import PY, ROOT

# (module, accepts --duration, default timeout s). Others' scripts run only if present.
SCRIPTS: list[tuple[str, bool, float]] = [
    ("latency", True, 600),
    ("loop_timing", True, 1200),
    ("cpu_mem", True, 600),
    ("wire_budget", True, 600),
    ("fleet", True, 2400),
    ("bench_control", False, 900),
    ("control_duty", False, 300),
    ("bench_sonar", False, 900),
    ("bench_protocol", False, 900),
]
# Flags a script accepts are read from its source, so others' scripts get only what they parse.
QUICK_ARGS = {"bench_control": ["--steps", "2000"]}  # used when a script has no --quick


def _control_figures(text: str) -> list[Figure]:
    """bench_control prints prose; turn its lines into table rows."""
    out: list[Figure] = []
    m = re.search(r"FusedNavigator\.step: median ([\d.]+) us, p99 ([\d.]+) us", text)
    if m:
        med, p99 = float(m.group(1)), float(m.group(2))
        out.append(
            Figure(
                "control.step",
                "control step (perception + fuzzy + two DIFs + supervisor)",
                "us",
                Stats(0, math.nan, med, p99, math.nan),
                target="median <= 100 us, p99 <= 300 us",
                met=med <= 100.0 and p99 <= 300.0,
                note="FusedNavigator.step on recorded office sweeps (bench_control)",
            )
        )
    m = re.search(
        r"([\d.]+) simulated s in ([\d.]+) s wall = ([\d.]+) simulated s per wall s", text
    )
    if m:
        ratio = float(m.group(3))
        out.append(
            Figure(
                "control.harness",
                "fast harness: simulated s per wall s, office run",
                "x",
                value=ratio,
                target=">= 100x",
                met=ratio >= 100.0,
                note=f"{m.group(1)} simulated s in {m.group(2)} s wall (bench_control)",
            )
        )
    m = re.search(
        r"observe, robot standing, see-through test on : min / median / max "
        r"([\d.]+) / ([\d.]+) / ([\d.]+) us",
        text,
    )
    if m:
        lo, med, hi = (float(v) for v in m.groups())
        out.append(
            Figure(
                "control.governor_standing",
                "safety governor memory, robot standing (see-through test)",
                "us",
                Stats(0, lo, med, math.nan, hi),
                note="SafetyGovernor.observe beside the office box (bench_control)",
            )
        )
    return out


ADAPTERS = {"bench_control": _control_figures}
START = "<!-- bench-table:start -->"
END = "<!-- bench-table:end -->"


@dataclass
class Run:
    module: str
    argv: list[str]
    rc: int
    seconds: float
    figures: list[Figure]
    text: str
    machine: dict[str, Any] = field(default_factory=dict)


def run_script(module: str, argv: list[str], timeout: float) -> Run:
    cmd = [PY, "-m", f"bench.{module}", *argv]
    print(f"$ {' '.join(['python', *cmd[1:]])}", flush=True)
    t0 = time.monotonic()
    try:
        p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout)
        rc, out, err = p.returncode, p.stdout, p.stderr
    except subprocess.TimeoutExpired as e:
        rc, out, err = -9, _text(e.stdout), _text(e.stderr) + f"\n(timeout after {timeout} s)"
    dt = time.monotonic() - t0
    figs = parse_figures(out)
    if not figs and module in ADAPTERS:
        figs = ADAPTERS[module](out)
    machine: dict[str, Any] = {}
    for line in out.splitlines():
        if line.startswith(JSON_TAG) and '"machine"' in line[:40]:
            machine = json.loads(line[len(JSON_TAG) :])["machine"]
    human = "\n".join(ln for ln in out.splitlines() if not ln.startswith(JSON_TAG))
    for ln in human.splitlines():
        print(f"  {ln}", flush=True)
    if rc != 0:
        tail = "\n".join(err.strip().splitlines()[-15:])
        print(f"  !! {module} exited {rc} after {dt:.0f} s:\n{tail}", flush=True)
    else:
        print(f"  ({dt:.0f} s)", flush=True)
    return Run(module, argv, rc, dt, figs, human, machine)


def _text(b: bytes | str | None) -> str:
    if b is None:
        return ""
    return b if isinstance(b, str) else b.decode(errors="replace")


def _central(f: Figure) -> float:
    if f.stats is not None:
        return f.stats.median
    return f.value if f.value is not None else math.nan


def _num(x: float | None, unit: str = "") -> str:
    if x is None or math.isnan(x):
        return "-"
    s = f"{x:.3g}"
    return f"{s} {unit}".rstrip() if unit else s


def table(runs: list[Run]) -> str:
    """Markdown: one row per figure key, in first-seen order, aggregated over repeats."""
    order: list[str] = []
    by_key: dict[str, list[tuple[Run, Figure]]] = {}
    for r in runs:
        for f in r.figures:
            if f.key not in by_key:
                order.append(f.key)
                by_key[f.key] = []
            by_key[f.key].append((r, f))
    rows = [
        "| figure | median | p99 | min / max | target | met | noise: median over runs "
        "(min..max) | note | command |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key in order:
        items = by_key[key]
        last_run, last = items[-1]
        centrals = [c for c in (_central(f) for _, f in items) if not math.isnan(c)]
        p99s = [f.stats.p99 for _, f in items if f.stats is not None]
        mins = [f.stats.min for _, f in items if f.stats is not None]
        maxs = [f.stats.max for _, f in items if f.stats is not None]
        med = statistics.median(centrals) if centrals else math.nan
        p99 = statistics.median(p99s) if p99s else math.nan
        mets = [f.met for _, f in items if f.met is not None]
        met = "" if not mets else ("yes" if all(mets) else ("no" if not any(mets) else "mixed"))
        if len(mets) > 1 and met == "mixed":
            met = f"mixed ({sum(mets)}/{len(mets)})"
        noise = "-"
        if len(centrals) > 1:
            noise = f"{_num(med)} ({_num(min(centrals))}..{_num(max(centrals))}), n={len(centrals)}"
        mm = f"{_num(min(mins))} / {_num(max(maxs))}" if mins else "-"
        cmd = f"`python -m bench.{last_run.module} {' '.join(last_run.argv)}`".replace(" `", "`")
        note = last.note.replace("|", "\\|")
        name = last.name.replace("|", "\\|")
        rows.append(
            f"| {name} | {_num(med, last.unit)} | {_num(p99)} | {mm} | {last.target or '-'} "
            f"| {met or '-'} | {noise} | {note} | {cmd} |"
        )
    return "\n".join(rows)


def write_readme(path: Path, block: str) -> None:
    text = path.read_text() if path.exists() else ""
    if START in text and END in text:
        head, rest = text.split(START, 1)
        _, tail = rest.split(END, 1)
        text = f"{head}{START}\n{block}\n{END}{tail}"
    else:
        text = f"{text}\n{START}\n{block}\n{END}\n"
    path.write_text(text)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--quick", action="store_true", help="pass --quick to every script")
    p.add_argument("--repeat", type=int, default=1)
    p.add_argument("--only", default="", help="comma-separated script names")
    p.add_argument("--skip", default="", help="comma-separated script names")
    p.add_argument("--once", default="", help="scripts run in the first repeat only (long ones)")
    p.add_argument("--duration", type=float, default=None, help="--duration for latency, cpu, wire")
    p.add_argument("--loop-duration", type=float, default=None, help="--duration for loop_timing")
    p.add_argument("--fleet-duration", type=float, default=None, help="--duration per fleet size")
    p.add_argument("--readme", type=Path, default=None, help="rewrite the table block in this file")
    p.add_argument("--json", type=Path, default=None, help="write all figures as JSON here")
    a = p.parse_args(argv)
    only = {x for x in a.only.split(",") if x}
    skip = {x for x in a.skip.split(",") if x}
    once = {x for x in a.once.split(",") if x}
    here = Path(__file__).resolve().parent
    plan: list[tuple[str, list[str], float]] = []
    for mod, has_duration, timeout in SCRIPTS:
        if (only and mod not in only) or mod in skip:
            continue
        if not (here / f"{mod}.py").exists():
            print(f"(bench.{mod} not present, skipped)")
            continue
        src = (here / f"{mod}.py").read_text()
        args: list[str] = []
        if a.quick:
            args = ["--quick"] if "--quick" in src else QUICK_ARGS.get(mod, [])
        dur = {"loop_timing": a.loop_duration, "fleet": a.fleet_duration}.get(mod, a.duration)
        if has_duration and dur is not None:
            args += ["--duration", f"{dur:g}"]
        plan.append((mod, args, timeout))
    start = machine_info()
    print(machine_line(start), flush=True)
    runs: list[Run] = []
    t0 = time.monotonic()
    for rep in range(a.repeat):
        if a.repeat > 1:
            print(f"--- repeat {rep + 1}/{a.repeat}", flush=True)
        for mod, args, timeout in plan:
            if rep > 0 and mod in once:
                continue
            runs.append(run_script(mod, args, timeout))
    end = machine_info()
    total = time.monotonic() - t0
    failed = sorted({r.module for r in runs if r.rc != 0})
    la0 = " ".join(f"{x:.2f}" for x in start["loadavg"])
    la1 = " ".join(f"{x:.2f}" for x in end["loadavg"])
    cmdline = "python -m bench.run_all " + " ".join(argv if argv is not None else sys.argv[1:])
    header = [
        f"Command: `{cmdline.strip()}` ({total / 60:.1f} min, {a.repeat} repeat(s))",
        "",
        f"Machine: {start['cpu']} x{start['cpus']} ({start['cpus_usable']} usable), "
        f"{start['platform']}, Python {start['python']}; load average {la0} at start, "
        f"{la1} at end; {start['utc']} .. {end['utc']} UTC.",
        "",
    ]
    if failed:
        header += [f"Failed scripts: {', '.join(failed)} (see their output).", ""]
    block = "\n".join(header) + table(runs)
    verbatim = [r for r in runs if (not r.figures or r.module in ADAPTERS) and r.rc == 0]
    if verbatim:
        seen: set[str] = set()
        block += "\n\nScripts with their own output format (last run):\n"
        for r in reversed(verbatim):
            if r.module in seen:
                continue
            seen.add(r.module)
            block += f"\n`python -m bench.{r.module} {' '.join(r.argv)}`".rstrip() + ":\n"
            block += "```\n" + r.text.strip() + "\n```\n"
    print("\n" + block, flush=True)
    if a.readme is not None:
        write_readme(a.readme, block)
        print(f"(table written to {a.readme})")
    if a.json is not None:
        from dataclasses import asdict

        a.json.write_text(
            json.dumps(
                [
                    {
                        "module": r.module,
                        "argv": r.argv,
                        "rc": r.rc,
                        "seconds": r.seconds,
                        "machine": r.machine,
                        "figures": [asdict(f) for f in r.figures],
                    }
                    for r in runs
                ],
                indent=1,
            )
        )
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
