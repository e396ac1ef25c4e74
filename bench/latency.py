"""Sensor-to-command and telemetry latency at 10 Hz, beside the echo floor, in one run.

    python -m bench.latency [--quick] [--duration S] [--relay pty|tcp]

Two robots run at once (same noise): emulator -> linetap -> daemon (navigating the office goal),
and emulator -> linetap -> `bench.echo_floor` (a PULSE per SIP, nothing else). linetap stamps
every packet with CLOCK_MONOTONIC: latency = first byte of the first host->robot packet after a
SIP minus the moment the SIP's last byte was written to the host's pty. ``--relay tcp``: linetap
offers the daemon a loopback TCP port instead of a pty (the daemon opens ``socket://``), as a
client of MobileSim/AMRISim sees it; the echo floor stays on the pty. Telemetry latency = the
same SIP moment to the receipt of the odom sample it produced by a Zenoh subscriber in this
(separate) process; an upper bound on "SIP arrival in the daemon -> subscriber" by the pty hop.
"""

from __future__ import annotations

import bisect
import json
import time
from typing import Any

from sim_firmware.launch import free_port

from .figures import Figure, Stats, emit
from .machine import base_parser, nice_note, print_header
from .procs import Fleet, endpoint
from .stack import OFFICE_GOAL, in_window, start_stack, wait_connected
from .taplog import sip_to_command, tap_log
from .zenoh_floor import KEY
from .ztap import TelemetryTap, send_goal, zenoh_session

WARMUP = 2.0


def telemetry_latency(
    odom: list[tuple[int, dict[str, object]]], sip_times: list[float], t0: float, t1: float
) -> list[float]:
    """Receipt of each new odom sample (new `t`) minus the newest SIP written before it."""
    out: list[float] = []
    last_t: object = None
    for t_ns, d in odom:
        t = t_ns / 1e9
        if d.get("t") == last_t:
            continue
        last_t = d.get("t")
        if not t0 <= t <= t1:
            continue
        i = bisect.bisect_right(sip_times, t) - 1
        if i >= 0:
            out.append(t - sip_times[i])
    return out


def stamped_latency(odom: list[tuple[int, dict[str, object]]], t0: float, t1: float) -> list[float]:
    """If the daemon attaches its CLOCK_MONOTONIC SIP-arrival stamp to odom (attachment
    ``t_sip=<s>`` or JSON ``{"t_sip": s}``), receipt minus that stamp."""
    out: list[float] = []
    for t_ns, d in odom:
        att = d.get("_attachment")
        if not isinstance(att, str) or not t0 <= t_ns / 1e9 <= t1:
            continue
        try:
            stamp = (
                float(json.loads(att)["t_sip"])
                if att.startswith("{")
                else float(att.split("t_sip=", 1)[1].split(";", 1)[0])
            )
        except (ValueError, KeyError, IndexError, TypeError):
            continue
        out.append(t_ns / 1e9 - stamp)
    return out


def main(argv: list[str] | None = None) -> int:
    p = base_parser(__doc__)
    p.add_argument("--duration", type=float, default=None, help="measured seconds (default 60)")
    p.add_argument(
        "--relay", choices=("pty", "tcp"), default="pty", help="daemon's side of linetap"
    )
    a = p.parse_args(argv)
    duration = a.duration or (8.0 if a.quick else 60.0)
    print_header(
        f"latency at 10 Hz, {duration:g} s, daemon ({a.relay}) beside echo floor"
        + nice_note(a.nice)
    )
    with Fleet(nice=a.nice) as fleet:
        st = start_stack(fleet, "lat", rate=10.0, seed=1, relay=a.relay)
        _fsim, fpty = fleet.emulator("sim-floor", seed=2)
        flog = fleet.dir / "tap-floor.csv"
        ftap, fport = fleet.linetap("tap-floor", fpty, fleet.dir / "robot-floor", flog)
        floor, _ = fleet.module("echo", "bench.echo_floor", [fport], "ECHO ready")
        zep = endpoint(free_port())
        _zpub, _ = fleet.module("zfloor", "bench.zenoh_floor", ["--listen", zep], "ZFLOOR ready")
        zrecv: list[float] = []

        def on_zfloor(sample: Any) -> None:
            t = time.monotonic()
            zrecv.append(t - json.loads(sample.payload.to_bytes())["t_mono"])

        with zenoh_session([st.endpoint, zep]) as z:
            zsub = z.declare_subscriber(KEY, on_zfloor)
            tel = TelemetryTap(st.prefix).attach(z)
            wait_connected([st], [tel], 30.0)
            send_goal(z, st.prefix, *OFFICE_GOAL)
            time.sleep(WARMUP)
            t0 = time.monotonic()
            time.sleep(duration)
            t1 = time.monotonic()
            tel.detach()
            zsub.undeclare()
            odom = list(tel.odom)
            zfloor = list(zrecv[int(WARMUP * 10) :])
        for proc in (st.daemon, floor, st.tap, ftap):
            if proc is not None:
                proc.stop()
        assert st.tap_log is not None
        rows = in_window(tap_log(st.tap_log), t0, t1)
        frows = in_window(tap_log(flog), t0, t1)

    lat, missed, sips = sip_to_command(rows)
    flat, fmissed, _ = sip_to_command(frows)
    tl = telemetry_latency(odom, sips, t0, t1)
    d, f, t = Stats.of(lat).scaled(1e3), Stats.of(flat).scaled(1e3), Stats.of(tl).scaled(1e3)
    emit(
        Figure(
            "latency.cmd",
            f"sensor-to-command latency, daemon over {a.relay}, 10 Hz",
            "ms",
            d,
            target="p50 <= 0.45 ms, p99 <= 1 ms",
            met=d.median <= 0.45 and d.p99 <= 1.0,
            note=f"{missed} SIPs without a command; floor median {f.median:.3g} ms",
        )
    )
    emit(
        Figure(
            "latency.floor",
            "sensor-to-command latency, echo floor (same pty path)",
            "ms",
            f,
            note=f"{fmissed} SIPs without a command",
        )
    )
    emit(
        Figure(
            "latency.added",
            "daemon median minus floor median",
            "ms",
            value=d.median - f.median,
        )
    )
    zs = Stats.of(zfloor).scaled(1e3)
    own = stamped_latency(odom, t0, t1)
    if own:
        os_ = Stats.of(own).scaled(1e3)
        emit(
            Figure(
                "latency.telemetry.stamped",
                "telemetry latency, daemon's own SIP-arrival stamp -> subscriber",
                "ms",
                os_,
                target="p50 <= 1 ms",
                met=os_.median <= 1.0,
            )
        )
    emit(
        Figure(
            "latency.telemetry",
            "telemetry latency, SIP on daemon pty -> odom at subscriber (other process)",
            "ms",
            t,
            target="p50 <= 1 ms",
            met=t.median <= 1.0,
            note=f"zenoh floor median {zs.median:.3g} ms",
        )
    )
    emit(
        Figure(
            "latency.zenoh_floor",
            "zenoh floor: put (stamped) -> subscriber callback, other process, loopback",
            "ms",
            zs,
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
