"""Daemon and emulator CPU (% of one core) and resident memory at 10 Hz and 50 Hz.

    python -m bench.cpu_mem [--quick] [--duration S]   (default 60 s, --quick 8 s)

Two robots at once (emulator on a pty -> daemon, no relay), office world, navigating goal to goal,
one daemon at 10 Hz and one at 50 Hz, with a subscriber on every telemetry key of both (so every
message is really sent). CPU = delta of utime+stime (/proc/<pid>/stat) over the window; memory =
VmRSS at the end and VmHWM (peak) from /proc/<pid>/status.
"""

from __future__ import annotations

import time
from typing import Any

from .figures import Figure, emit
from .machine import base_parser, cpu_over, nice_note, print_header, rss_mb
from .procs import Fleet
from .stack import OFFICE_GOAL, GoalPinger, start_stack, wait_connected
from .ztap import TelemetryTap, zenoh_session

RATES = (10.0, 50.0)
CPU_TARGET = {10.0: 5.0, 50.0: 15.0}
RSS_TARGET = 100.0


def navigating_share(tap: TelemetryTap, t0: float) -> float:
    modes = [d.get("mode") for t, d in tap.status if t / 1e9 >= t0]
    return sum(m == "navigating" for m in modes) / max(1, len(modes))


def main(argv: list[str] | None = None) -> int:
    p = base_parser(__doc__)
    p.add_argument("--duration", type=float, default=None, help="measured seconds (default 60)")
    a = p.parse_args(argv)
    duration = a.duration or (8.0 if a.quick else 60.0)
    print_header(
        f"CPU and memory at 10 and 50 Hz, {duration:g} s, all telemetry subscribed"
        + nice_note(a.nice)
    )
    with Fleet(nice=a.nice) as fleet:
        stacks = [start_stack(fleet, f"cpu{int(r)}", rate=r, tap=False, seed=1 + i)
                  for i, r in enumerate(RATES)]  # fmt: skip
        counts: dict[str, int] = {}

        def count(sample: Any) -> None:
            k = str(sample.key_expr)
            counts[k] = counts.get(k, 0) + 1

        with zenoh_session([s.endpoint for s in stacks]) as z:
            taps = [TelemetryTap(s.prefix).attach(z) for s in stacks]
            wait_connected(stacks, taps, 30.0)
            subs = [z.declare_subscriber(f"{s.prefix}/**", count) for s in stacks]
            with GoalPinger(z, taps, [OFFICE_GOAL, (0.0, 0.0)]):
                time.sleep(2.0)
                pids = {
                    f"{k}.{s.name}": getattr(s, k).pid for s in stacks for k in ("daemon", "sim")
                }
                counts.clear()
                cpu, win_t0, _ = cpu_over(pids, duration)
                got = dict(counts)
                nav_share = {
                    s.name: navigating_share(t, win_t0) for s, t in zip(stacks, taps, strict=True)
                }
                rss = {k: (rss_mb(pid), rss_mb(pid, "VmHWM")) for k, pid in pids.items()}
            for sub in subs:
                sub.undeclare()
            for t in taps:
                t.detach()
        for rate, s in zip(RATES, stacks, strict=True):
            dk, sk = f"daemon.{s.name}", f"sim.{s.name}"
            tgt = CPU_TARGET[rate]
            emit(
                Figure(
                    f"cpu.daemon.{int(rate)}hz",
                    f"daemon CPU at {rate:g} Hz, all telemetry published",
                    "% of a core",
                    value=cpu[dk],
                    target=f"<= {tgt:g} %",
                    met=cpu[dk] <= tgt,
                    note=f"{duration:g} s, navigating {100 * nav_share[s.name]:.0f} % of cycles; "
                    "messages/s: "
                    + ", ".join(
                        f"{k.rsplit('/', 1)[-1]} {v / duration:.0f}"
                        for k, v in sorted(got.items())
                        if k.startswith(s.prefix + "/")
                    ),
                )
            )
            emit(
                Figure(
                    f"rss.daemon.{int(rate)}hz",
                    f"daemon resident memory at {rate:g} Hz",
                    "MiB",
                    value=rss[dk][0],
                    target=f"<= {RSS_TARGET:g} MB",
                    met=rss[dk][1] <= RSS_TARGET,
                    note=f"peak (VmHWM) {rss[dk][1]:.1f} MiB",
                )
            )
            emit(
                Figure(
                    f"cpu.sim.{int(rate)}hz",
                    f"emulator CPU beside the {rate:g} Hz daemon",
                    "% of a core",
                    value=cpu[sk],
                    note=f"RSS {rss[sk][0]:.1f} MiB, peak {rss[sk][1]:.1f} MiB",
                )
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
