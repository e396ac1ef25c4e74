"""Loop timing at 10 Hz and 50 Hz, side by side: period error and overruns.

    python -m bench.loop_timing [--quick] [--duration S]   (default 300 s, --quick 10 s)

Two robots run at once (emulator -> linetap -> daemon, office world, navigating goal to goal):
one daemon at 10 Hz, one at 50 Hz. Period error = difference of the daemon's own cycle stamps
(`status.t`, published every cycle) minus the nominal period; the same from the first command
byte of each cycle on the wire (linetap); overruns = the daemon's counter over the window.
"""

from __future__ import annotations

import itertools

from .figures import Figure, Stats, emit
from .machine import base_parser, nice_note, print_header
from .procs import Fleet
from .stack import in_window, navigate_window, period_errors, start_stack, wire_periods
from .taplog import SIP_IDS, tap_log

RATES = (10.0, 50.0)
SIP_PERIOD = 0.1


def main(argv: list[str] | None = None) -> int:
    p = base_parser(__doc__)
    p.add_argument("--duration", type=float, default=None, help="measured seconds (default 300)")
    a = p.parse_args(argv)
    duration = a.duration or (10.0 if a.quick else 300.0)
    print_header(
        f"loop timing at {' and '.join(f'{r:g}' for r in RATES)} Hz, {duration:g} s"
        + nice_note(a.nice)
    )
    with Fleet(nice=a.nice) as fleet:
        stacks = [start_stack(fleet, f"loop{int(r)}", rate=r, seed=1 + i) for i, r in
                  enumerate(RATES)]  # fmt: skip
        taps, t0, t1 = navigate_window(stacks, duration)
        for rate, s, tap in zip(RATES, stacks, taps, strict=True):
            errs, gaps, overruns = period_errors(tap.status, rate, t0, t1)
            assert s.tap_log is not None
            rows = in_window(tap_log(s.tap_log), t0, t1)
            wire = wire_periods(rows, rate)
            sips = sorted(r["t_out"] for r in rows if r["dir"] == "r2h" and r["id"] in SIP_IDS
                          and r["t_out"] is not None)  # fmt: skip
            sip_err = Stats.of([abs(b - a - SIP_PERIOD) for a, b in itertools.pairwise(sips)])
            st = Stats.of([abs(e) for e in errs]).scaled(1e3)
            emit(
                Figure(
                    f"loop.{int(rate)}hz",
                    f"loop period |error| at {rate:g} Hz (daemon stamps)",
                    "ms",
                    st,
                    target="p99 <= 2 ms, overruns 0",
                    met=st.p99 <= 2.0 and overruns == 0,
                    note=f"overruns {overruns}, {gaps} status gaps, {duration:g} s",
                )
            )
            ws = Stats.of([abs(e) for e in wire]).scaled(1e3)
            emit(
                Figure(
                    f"loop.{int(rate)}hz.wire",
                    f"loop period |error| at {rate:g} Hz (first command byte on the wire)",
                    "ms",
                    ws,
                )
            )
            emit(
                Figure(
                    f"loop.{int(rate)}hz.sip",
                    f"emulator SIP period |error| beside the {rate:g} Hz daemon (input jitter)",
                    "ms",
                    sip_err.scaled(1e3),
                    note="the daemon phase-locks its ticks to SIP arrival",
                )
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
