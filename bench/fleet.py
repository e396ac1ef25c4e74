"""Scale with fleet size: 1, 4, 8 and 16 emulated robots, each with its own daemon, on one Zenoh
network (a full mesh of peers with explicit endpoints) on this machine.

    python -m bench.fleet [--quick] [--duration S] [--sizes 1,4,8,16]
    (default 60 s per size; --quick: sizes 1,2 for 5 s)

Per size: every daemon's cycle rate (from its own status counters) and loop period |error|,
overruns, mean per-robot daemon and emulator CPU, telemetry latency of robot 0 (behind linetap:
SIP on its pty -> odom at this process' subscriber), and a namespacing check: e-stop engaged on
robot 0 only must latch on robot 0 and on no other robot.
"""

from __future__ import annotations

import json
import time
from typing import Any

from .figures import Figure, Stats, emit
from .latency import telemetry_latency
from .machine import base_parser, cpu_over, nice_note, print_header
from .procs import Fleet, wait_for
from .stack import (
    OFFICE_GOAL,
    GoalPinger,
    Stack,
    counter_delta,
    cycle_rate,
    in_window,
    period_errors,
    start_stack,
    wait_connected,
)
from .taplog import sip_to_command, tap_log
from .ztap import TelemetryTap, zenoh_session

RATE = 10.0
CPU_RATIO_TARGET = 1.5


def check_namespacing(z: Any, taps: list[TelemetryTap]) -> tuple[bool, str]:
    """Engage e-stop on robot 0 only; it must latch there and nowhere else."""
    if len(taps) < 2:
        return True, "single robot"
    z.put(f"{taps[0].prefix}/cmd/estop", json.dumps({"action": "engage"}))
    ok0 = wait_for(lambda: bool((taps[0].last_status() or {}).get("estop")), 5.0)
    time.sleep(1.0)  # time for any cross-talk to show up
    leaked = [t.prefix for t in taps[1:] if (t.last_status() or {}).get("estop")]
    z.put(f"{taps[0].prefix}/cmd/estop", json.dumps({"action": "clear"}))
    detail = f"robot 0 latched: {ok0}; others latched: {leaked or 'none'}"
    return ok0 and not leaked, detail


def run_size(n: int, duration: float, nice: int = 0) -> dict[str, Any]:
    with Fleet(nice=nice) as fleet:
        stacks: list[Stack] = []
        for i in range(n):
            stacks.append(
                start_stack(
                    fleet,
                    f"r{i}",
                    rate=RATE,
                    tap=i == 0,
                    seed=1 + i,
                    connect=[s.endpoint for s in stacks],
                )
            )
        with zenoh_session([s.endpoint for s in stacks]) as z:
            taps = [TelemetryTap(s.prefix).attach(z) for s in stacks]
            wait_connected(stacks, taps, 30.0 + 4.0 * n)
            with GoalPinger(z, taps, [OFFICE_GOAL, (0.0, 0.0)]):
                time.sleep(2.0)
                pids = {
                    f"{k}.{s.name}": getattr(s, k).pid for s in stacks for k in ("daemon", "sim")
                }
                cpu, t0, t1 = cpu_over(pids, duration)
            odom0 = list(taps[0].odom)
            ns_ok, ns_detail = check_namespacing(z, taps)
            for t in taps:
                t.detach()
        for s in stacks:
            s.daemon.stop()
        assert stacks[0].tap is not None and stacks[0].tap_log is not None
        stacks[0].tap.stop()
        rows = in_window(tap_log(stacks[0].tap_log), t0, t1)
        _, _, sips = sip_to_command(rows)
    rates = [cycle_rate(t.status, t0, t1) for t in taps]
    errs: list[float] = []
    overruns = 0
    for t in taps:
        e, _, o = period_errors(t.status, RATE, t0, t1)
        errs += [abs(x) for x in e]
        overruns += o
    late = sum(counter_delta(t.status, "late_sips", t0, t1) for t in taps)
    d_cpu = [v for k, v in cpu.items() if k.startswith("daemon.")]
    s_cpu = [v for k, v in cpu.items() if k.startswith("sim.")]
    return {
        "n": n,
        "rates": Stats.of(rates),
        "period_err_ms": Stats.of(errs).scaled(1e3),
        "overruns": overruns,
        "late_sips": late,
        "daemon_cpu": sum(d_cpu) / len(d_cpu),
        "daemon_cpu_max": max(d_cpu),
        "sim_cpu": sum(s_cpu) / len(s_cpu),
        "telemetry_ms": Stats.of(telemetry_latency(odom0, sips, t0, t1)).scaled(1e3),
        "namespacing": (ns_ok, ns_detail),
    }


def main(argv: list[str] | None = None) -> int:
    p = base_parser(__doc__)
    p.add_argument("--duration", type=float, default=None, help="measured seconds per size")
    p.add_argument("--sizes", default=None, help="comma-separated fleet sizes (default 1,4,8,16)")
    a = p.parse_args(argv)
    duration = a.duration or (5.0 if a.quick else 60.0)
    sizes = [int(x) for x in (a.sizes or ("1,2" if a.quick else "1,4,8,16")).split(",")]
    print_header(f"fleet sizes {sizes}, {duration:g} s each, {RATE:g} Hz" + nice_note(a.nice))
    base: float | None = None
    for n in sizes:
        r = run_size(n, duration, a.nice)
        if base is None:
            base = r["daemon_cpu"]
        ratio = r["daemon_cpu"] / base if base else float("nan")
        rates: Stats = r["rates"]
        holds = rates.min >= 0.98 * RATE and rates.max <= 1.02 * RATE and r["overruns"] == 0
        emit(
            Figure(
                f"fleet.{n}.rate",
                f"fleet of {n}: daemon cycle rates",
                "Hz",
                rates,
                target="every daemon holds 10 Hz, 0 overruns",
                met=holds,
                note=f"overruns {r['overruns']}, late SIPs {r['late_sips']}, period |error| "
                f"{r['period_err_ms'].fmt('ms')}",
            )
        )
        emit(
            Figure(
                f"fleet.{n}.cpu",
                f"fleet of {n}: mean per-robot daemon CPU",
                "% of a core",
                value=r["daemon_cpu"],
                target=f"<= {CPU_RATIO_TARGET:g}x the 1-robot figure",
                met=ratio <= CPU_RATIO_TARGET,
                note=f"{ratio:.2f}x of size {sizes[0]}; max {r['daemon_cpu_max']:.2f} %; "
                f"emulator mean {r['sim_cpu']:.2f} %",
            )
        )
        emit(
            Figure(
                f"fleet.{n}.telemetry",
                f"fleet of {n}: telemetry latency of robot 0",
                "ms",
                r["telemetry_ms"],
            )
        )
        ok, detail = r["namespacing"]
        emit(
            Figure(
                f"fleet.{n}.namespacing",
                f"fleet of {n}: commands reach only their robot",
                target="no cross-talk",
                met=ok,
                value=None,
                note=detail,
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
