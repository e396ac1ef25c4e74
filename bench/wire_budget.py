"""Wire budget: bytes per cycle each way and their share of the 100 ms cycle at 9600, 38400 and
115200 baud, for MobileSim-style (16 sonar per SIP) and real-firmware-style sonar schedules;
and whether the loop holds 10 Hz with the emulator pacing its output at 9600 baud.

    python -m bench.wire_budget [--quick] [--duration S]   (default 60 s, --quick 8 s)

First the encoded sizes from the protocol/firmware codecs (no I/O), then three robots at once
(emulator -> linetap -> daemon at 10 Hz, navigating, the daemon kept at 9600 baud): MobileSim
style (`--identity-name MobileSim --sonar-schedule all`), real-firmware style (`--sonar-schedule
firmware`), and MobileSim style paced at 9600 baud (`--baud 9600`). Bytes are counted per SIP
interval from the linetap packet log. 8N1 = 10 bits per byte.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections import Counter
from collections.abc import Sequence
from typing import Any

from protocol import commands_si
from protocol.commands import Command
from protocol.geometry import params_for
from sim_firmware.fw_packets import SipInputs, build_sip

from .figures import Figure, Stats, emit
from .machine import base_parser, nice_note, print_header
from .procs import Fleet
from .stack import counter_delta, cycle_rate, in_window, navigate_window, period_errors, start_stack
from .taplog import SIP_IDS, tap_log

BAUDS = (9600, 38400, 115200)
CYCLE = 0.1  # s, SIP period (§2.5)
CMD_SHARE_TARGET = 20.0  # % of the cycle at 9600 baud


def share(nbytes: float, baud: int, cycle: float = CYCLE) -> float:
    """Percent of `cycle` the bytes occupy on a `baud` 8N1 line."""
    return 100.0 * nbytes * 10.0 / baud / cycle


def encoded_sizes() -> dict[str, int]:
    params = params_for("p3dx-sh")

    def sip(n: int, mobilesim: bool) -> int:
        s = SipInputs(
            odom=(1.0, 2.0, 0.5), v=0.3, w=0.1, battery_v=12.5, stalled=False, bumped=(0, 0),
            motors_enabled=True, sonar_on=True, sonar={i: 1.0 for i in range(n)},
            heading_setpoint=None, moving=True,
        )  # fmt: skip
        return len(build_sip(params, s, mobilesim=mobilesim))

    return {
        "SIP MobileSim tail, 16 sonar": sip(16, True),
        "SIP ARCOS tail, 16 sonar": sip(16, False),
        "SIP ARCOS tail, 4 sonar": sip(4, False),
        "SIP ARCOS tail, 2 sonar": sip(2, False),
        "SIP ARCOS tail, 0 sonar": sip(0, False),
        "VEL": len(commands_si.vel(0.3)),
        "RVEL": len(commands_si.rvel(0.2)),
        "VEL + RVEL": len(commands_si.vel(0.3)) + len(commands_si.rvel(0.2)),
        "PULSE": len(commands_si.pulse()),
    }


def robot_bytes_per_cycle(rows: Sequence[dict[str, Any]]) -> list[int]:
    """Robot->host bytes in each complete SIP interval (the SIP and anything after it)."""
    sips = sorted(r["t_out"] for r in rows if r["dir"] == "r2h" and r["id"] in SIP_IDS
                  and r["t_out"] is not None)  # fmt: skip
    n = max(0, len(sips) - 1)
    out = [0] * n
    for r in rows:
        if r["dir"] == "r2h" and r["t_out"] is not None:
            i = bisect.bisect_right(sips, r["t_out"] + 1e-9) - 1
            if 0 <= i < n:
                out[i] += r["length"]
    return out


def host_bursts(rows: Sequence[dict[str, Any]], gap: float = 0.004) -> list[tuple[int, str]]:
    """Host->robot bytes per daemon cycle (packets closer than `gap` s form one cycle's burst),
    with the burst's command names."""
    out: list[tuple[int, list[str]]] = []
    last = -math.inf
    for r in rows:
        if r["dir"] != "h2r":
            continue
        if r["t_first"] - last > gap:
            out.append((0, []))
        last = r["t_first"]
        n, names = out[-1]
        out[-1] = (n + r["length"], [*names, _cmd_name(r["id"])])
    return [(n, "+".join(names)) for n, names in out]


def _cmd_name(cid: int) -> str:
    try:
        return Command(cid).name
    except ValueError:
        return str(cid)


def main(argv: list[str] | None = None) -> int:
    p = base_parser(__doc__)
    p.add_argument("--duration", type=float, default=None, help="measured seconds (default 60)")
    a = p.parse_args(argv)
    duration = a.duration or (8.0 if a.quick else 60.0)
    print_header(f"wire budget, {duration:g} s per schedule, 10 Hz" + nice_note(a.nice))
    sizes = encoded_sizes()
    print("encoded sizes (bytes, framing included): "
          + ", ".join(f"{k} {v}" for k, v in sizes.items()))  # fmt: skip
    for k, v in sizes.items():
        emit(Figure(f"wire.size.{k}", f"encoded size: {k}", "B", value=float(v),
                    note=", ".join(f"{share(v, b):.1f} % at {b}" for b in BAUDS)))  # fmt: skip
    setups = {
        "mobilesim": ["--identity-name", "MobileSim", "--sonar-schedule", "all"],
        "firmware": ["--sonar-schedule", "firmware"],
        "mobilesim-9600": ["--identity-name", "MobileSim", "--sonar-schedule", "all"],
    }
    with Fleet(nice=a.nice) as fleet:
        stacks = [
            start_stack(fleet, f"wire-{k}", rate=10.0, seed=1 + i, sim_extra=extra,
                        baud=9600 if k.endswith("9600") else None)
            for i, (k, extra) in enumerate(setups.items())
        ]  # fmt: skip
        taps, t0, t1 = navigate_window(stacks, duration)
        for (kind, _), s, tap in zip(setups.items(), stacks, taps, strict=True):
            assert s.tap_log is not None
            rows = in_window(tap_log(s.tap_log), t0, t1)
            bursts = host_bursts(rows)
            rs, hs = Stats.of(robot_bytes_per_cycle(rows)), Stats.of([n for n, _ in bursts])
            mix = Counter(names for _, names in bursts).most_common(4)
            per_s = sum(n for n, _ in bursts) / (t1 - t0)
            if kind == "mobilesim-9600":
                sips = sorted(r["t_out"] for r in rows if r["dir"] == "r2h" and r["id"] in SIP_IDS)
                periods = Stats.of([b - a for a, b in itertools.pairwise(sips)])
                errs, _, overruns = period_errors(tap.status, 10.0, t0, t1)
                es = Stats.of([abs(e) for e in errs]).scaled(1e3)
                late = counter_delta(tap.status, "late_sips", t0, t1)
                sip_rate = (len(sips) - 1) / (sips[-1] - sips[0]) if len(sips) > 1 else math.nan
                loop_rate = cycle_rate(tap.status, t0, t1)
                holds = abs(sip_rate - 10.0) < 0.2 and abs(loop_rate - 10.0) < 0.2
                emit(
                    Figure(
                        "wire.9600.loop",
                        "paced 9600 baud, MobileSim SIPs: daemon loop rate",
                        "Hz",
                        value=loop_rate,
                        target="holds 10 Hz",
                        met=holds and overruns == 0,
                        note=f"SIPs {sip_rate:.2f}/s (period median {1e3 * periods.median:.1f} ms,"
                        f" p99 {1e3 * periods.p99:.1f} ms), overruns {overruns}, late SIPs {late},"
                        f" period |error| {es.fmt('ms')}, r2h {rs.median:.0f} B/cycle = "
                        f"{share(rs.median, 9600):.0f} % of the wire",
                    )
                )
                continue
            label = (
                "MobileSim-style (16 sonar/SIP)" if kind == "mobilesim" else "real-firmware-style"
            )
            emit(
                Figure(
                    f"wire.{kind}.r2h",
                    f"robot->host bytes per cycle, {label}",
                    "B",
                    rs,
                    note=", ".join(f"{share(rs.median, b):.1f} % at {b}" for b in BAUDS),
                )
            )
            cmd9600 = share(hs.p99, 9600)
            emit(
                Figure(
                    f"wire.{kind}.h2r",
                    f"host->robot (daemon) bytes per daemon cycle, {label}",
                    "B",
                    hs,
                    target=f"p99 <= {CMD_SHARE_TARGET:g} % of the cycle at 9600",
                    met=cmd9600 <= CMD_SHARE_TARGET,
                    note=", ".join(f"median {share(hs.median, b):.1f} % at {b}" for b in BAUDS)
                    + f"; p99 {cmd9600:.1f} % at 9600; mean {per_s:.0f} B/s = "
                    f"{share(per_s * CYCLE, 9600):.1f} % of 9600; cycles: "
                    + ", ".join(f"{k} x{v}" for k, v in mix),
                )
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
