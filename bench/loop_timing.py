"""Loop timing at 10 Hz and 50 Hz, side by side: period error and overruns.

    python -m bench.loop_timing [--quick] [--duration S]   (default 300 s, --quick 10 s)
    python -m bench.loop_timing --mode planned [--map FILE] [--duration S]

Two robots run at once (emulator -> linetap -> daemon, office world, navigating goal to goal):
one daemon at 10 Hz, one at 50 Hz. Period error = difference of the daemon's own cycle stamps
(`status.t`, published every cycle) minus the nominal period; the same from the first command
byte of each cycle on the wire (linetap); overruns = the daemon's counter over the window.

``--mode planned``: one robot at 10 Hz with the planned navigator on a given map (``--map``; by
default the office world written as a MobileRobots .map), emulator and daemon on the same map,
all telemetry on (``<p>/map`` and ``<p>/path`` included). Besides the period error and overruns
of that process stack it reports the daemon's CPU per cycle, and, from a second run with the
daemon in this process (``sim://`` on the same map, real time), the cycle's own duration (drain
-> step -> command -> publish), the navigator's mapping + planning + MCL per step and the
``<p>/map`` + ``<p>/path`` publication per cycle (``bridge/maptelemetry.py``).
"""

from __future__ import annotations

import itertools
import json
import statistics
import threading
import time
from pathlib import Path
from typing import Any

from .figures import Figure, Stats, emit
from .machine import CpuWindow, base_parser, nice_note, print_header
from .procs import Fleet
from .stack import (
    OFFICE_GOAL,
    in_window,
    navigate_window,
    period_errors,
    start_stack,
    wire_periods,
)
from .taplog import SIP_IDS, tap_log

RATES = (10.0, 50.0)
SIP_PERIOD = 0.1


def main(argv: list[str] | None = None) -> int:
    p = base_parser(__doc__)
    p.add_argument("--duration", type=float, default=None, help="measured seconds (default 300)")
    p.add_argument("--mode", choices=["paper", "planned"], default="paper", help="nav.mode")
    p.add_argument("--map", metavar="FILE", help="planned: the given map (default: office)")
    a = p.parse_args(argv)
    duration = a.duration or (10.0 if a.quick else 300.0)
    if a.mode == "planned":
        return planned(duration, a.map, a.nice)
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


def _office_map(where: Path) -> str:
    from sim_firmware.world import load_world, map_text

    mp = where / "office.map"
    mp.write_text(map_text(load_world("office"), {"Goal1": (*OFFICE_GOAL, 0.0), "Home": (0, 0, 0)}))
    return str(mp)


def planned(duration: float, map_file: str | None, nice: int) -> int:
    """10 Hz, planned mode on a map, telemetry on: processes, then the daemon in-process."""
    print_header(f"loop timing at 10 Hz, planned mode with a map, {duration:g} s" + nice_note(nice))
    with Fleet(nice=nice) as fleet:
        mp = map_file or _office_map(fleet.dir)
        s = start_stack(
            fleet, "planned10", rate=10.0, world=mp, daemon_env={"PIONEER_BRIDGE_NAV_MAP": mp}
        )
        cpu = CpuWindow({"daemon": s.daemon.pid})
        used: dict[str, float] = {}
        # the window of navigate_window (after its 2 s settle), stopped before it stops the daemon
        timers = [
            threading.Timer(2.0, cpu.start),
            threading.Timer(2.0 + 0.95 * duration, lambda: used.update(cpu.stop())),
        ]
        for t in timers:
            t.start()
        taps, t0, t1 = navigate_window([s], duration)
        for t in timers:
            t.join()
        use = used.get("daemon", float("nan"))  # % of a core
        errs, gaps, overruns = period_errors(taps[0].status, 10.0, t0, t1)
        periods = Stats.of([0.1 + e for e in errs]).scaled(1e3)
        emit(
            Figure(
                "loop.planned.10hz.period",
                "cycle period, planned mode + map + telemetry (daemon stamps)",
                "ms",
                periods,
                target="overruns 0",
                met=overruns == 0 and periods.n > 0,
                note=f"overruns {overruns}, {gaps} status gaps, {duration:g} s",
            )
        )
        emit(
            Figure(
                "loop.planned.10hz.cpu",
                "daemon CPU per cycle, planned mode + map (process, all threads)",
                "ms",
                value=use / 100.0 * 1000.0 / 10.0,  # share of a core x ms per cycle
                note=f"{use:.1f} % of a core",
            )
        )
        inproc(mp, duration)
    return 0


def inproc(map_file: str, duration: float) -> None:
    """The daemon in this process on ``sim://`` (same map, real time), the cycle timed."""
    import zenoh

    from bridge.config import load_config
    from bridge.loop import Daemon
    from bridge.zconf import client_config
    from sim_firmware.launch import free_port

    ep = f"tcp/127.0.0.1:{free_port()}"
    cfg = load_config(
        environ={},
        cli={
            "robot": {"port": f"sim://{map_file}?seed=1", "name": "bench"},
            "zenoh": {"listen": [ep]},
            "nav": {"map": map_file},
            "log": {"level": "WARNING"},
        },
    )
    d = Daemon(cfg)
    busy: list[float] = []
    busy_cpu: list[float] = []
    nav_cost: list[float] = []
    pub_cost: list[float] = []
    pub_cpu: list[float] = []
    cycle, publish = d.cycle, d.maptel.publish

    def timed_cycle(now: float, dt: float) -> None:
        nav = d.machine.navigator
        if getattr(nav, "timer", 0) is None:
            # PlannedDiagnostics.cost: mapping + planning + MCL, CPU time of the daemon thread
            nav.timer = time.thread_time
        t, c = time.perf_counter(), time.thread_time()
        cycle(now, dt)
        busy.append(time.perf_counter() - t)
        busy_cpu.append(time.thread_time() - c)
        diag = d._last_out.nav_diag
        if diag is not None and getattr(diag, "cost", 0.0) > 0.0:
            nav_cost.append(diag.cost)

    def timed_publish(*args: Any) -> None:
        t, c = time.perf_counter(), time.thread_time()
        publish(*args)
        pub_cost.append(time.perf_counter() - t)
        pub_cpu.append(time.thread_time() - c)

    d.cycle = timed_cycle  # type: ignore[method-assign]
    d.maptel.publish = timed_publish  # type: ignore[method-assign]
    th = threading.Thread(target=d.run, name="daemon", daemon=True)
    th.start()
    goals = ["Goal1", "Home"]
    sent = 0
    try:
        with zenoh.open(client_config([ep])) as z:
            end = time.monotonic() + 30.0
            while not (d.link.connected and d.robot is not None) and time.monotonic() < end:
                time.sleep(0.05)
            busy.clear()
            busy_cpu.clear()
            nav_cost.clear()
            pub_cost.clear()
            pub_cpu.clear()
            over0 = d.schedule.overruns
            t_end = time.monotonic() + duration
            while time.monotonic() < t_end:
                if d.machine.mode == "idle":
                    body = json.dumps({"name": goals[sent % 2]})
                    for _ in z.get("pioneer/bench/goal", payload=body, timeout=2.0):
                        pass
                    sent += 1
                time.sleep(0.2)
            overruns = d.schedule.overruns - over0
            maps, paths = d.maptel.maps_sent, d.maptel.paths_sent
    finally:
        d.stop_event.set()
        th.join(10)
    b = Stats.of(busy).scaled(1e3)
    emit(
        Figure(
            "loop.planned.inproc.cycle",
            "cycle duration in-process (wall: drain, step, command, publish), planned + map",
            "ms",
            b,
            target="overruns 0",
            met=overruns == 0,
            note=f"overruns {overruns}, {sent} goals sent, {maps} map + {paths} path msgs",
        )
    )
    emit(
        Figure(
            "loop.planned.inproc.cycle_cpu",
            "cycle CPU time in-process (daemon thread), planned + map",
            "ms",
            Stats.of(busy_cpu).scaled(1e3),
        )
    )
    nc = Stats.of(nav_cost).scaled(1e3)
    emit(
        Figure(
            "loop.planned.inproc.nav_cost",
            "mapping + planning + MCL per navigating step (thread CPU, PlannedDiagnostics.cost)",
            "ms",
            nc,
            target="median <= 2 ms",
            met=nc.n > 0 and nc.median <= 2.0,
        )
    )
    pc = Stats.of(pub_cost).scaled(1e3)
    heavy = sorted(pub_cost)[-max(1, maps) :] if pub_cost else []
    cpu = Stats.of(pub_cpu).scaled(1e3)
    emit(
        Figure(
            "loop.planned.inproc.maptel",
            "<p>/map + <p>/path publication per cycle, wall (bridge/maptelemetry.py)",
            "ms",
            pc,
            note=f"the {len(heavy)} costliest (map cycles): median "
            f"{1e3 * statistics.median(heavy) if heavy else float('nan'):.2f} ms; thread CPU "
            f"p99 {cpu.p99:.2f} / max {cpu.max:.2f} ms",
        )
    )


if __name__ == "__main__":
    raise SystemExit(main())
