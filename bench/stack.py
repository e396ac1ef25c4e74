"""One robot under test: emulator (+ linetap) + daemon, and the measurements made on it."""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sim_firmware.launch import free_port

from .procs import Fleet, Proc, endpoint, wait_for
from .ztap import TelemetryTap, send_goal, zenoh_session


@dataclass
class Stack:
    name: str
    sim: Proc
    daemon: Proc
    endpoint: str
    tap: Proc | None = None
    tap_log: Path | None = None

    @property
    def prefix(self) -> str:
        return f"pioneer/{self.name}"


def start_stack(
    fleet: Fleet,
    name: str,
    *,
    rate: float = 10.0,
    tap: bool = True,
    seed: int = 1,
    world: str = "office",
    baud: int | None = None,
    sim_extra: Sequence[str] = (),
    connect: Sequence[str] = (),
    relay: str = "pty",
    daemon_env: dict[str, str] | None = None,
) -> Stack:
    """Emulator on a pty, optionally behind linetap (offering the daemon a pty, or with
    ``relay="tcp"`` a loopback TCP port), and a daemon listening on a free port."""
    sim, pty = fleet.emulator(f"sim-{name}", world=world, seed=seed, baud=baud, extra=sim_extra)
    tap_proc: Proc | None = None
    log: Path | None = None
    port = pty
    if tap:
        log = fleet.dir / f"tap-{name}.csv"
        tap_proc, port = fleet.linetap(
            f"tap-{name}", pty, fleet.dir / f"robot-{name}", log, tcp=relay == "tcp"
        )
    ep = endpoint(free_port())
    d = fleet.daemon(
        name, port, listen=[ep], connect=connect, rate=rate, baud=baud or 9600, env=daemon_env
    )
    return Stack(name, sim, d, ep, tap_proc, log)


def wait_connected(stacks: Sequence[Stack], taps: Sequence[TelemetryTap], timeout: float) -> None:
    def ok() -> bool:
        return all(t.connected() for t in taps)

    if not wait_for(ok, timeout):
        bad = [s for s, t in zip(stacks, taps, strict=True) if not t.connected()]
        detail = "\n".join(f"--- {s.name}:\n{s.daemon.tail()}\n{s.sim.tail(5)}" for s in bad)
        raise RuntimeError(f"daemons not connected after {timeout} s:\n{detail}")


def in_window(rows: Sequence[dict[str, Any]], t0: float, t1: float) -> list[dict[str, Any]]:
    return [r for r in rows if t0 <= r["t_first"] <= t1]


OFFICE_GOAL = (5.0, 5.5)  # the paper's goal in the office world


class GoalPinger:
    """Keeps robots navigating: whenever one reports mode idle, send it the other goal."""

    def __init__(
        self, session: Any, taps: Sequence[TelemetryTap], goals: Sequence[tuple[float, float]]
    ) -> None:
        self.session, self.taps, self.goals = session, list(taps), list(goals)
        self.sent = [0] * len(self.taps)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> GoalPinger:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5)

    def _run(self) -> None:
        last_sent = [-math.inf] * len(self.taps)
        while not self._stop.wait(0.25):
            for i, tap in enumerate(self.taps):
                st = tap.last_status()
                now = time.monotonic()
                if st and st.get("mode") == "idle" and now - last_sent[i] > 2.0:
                    x, y = self.goals[self.sent[i] % len(self.goals)]
                    send_goal(self.session, tap.prefix, x, y)
                    self.sent[i] += 1
                    last_sent[i] = now


def navigate_window(
    stacks: Sequence[Stack], duration: float, settle: float = 2.0
) -> tuple[list[TelemetryTap], float, float]:
    """Subscribe to every stack, drive office goal <-> origin, record ``duration`` s after
    ``settle`` s, then stop the daemons and taps. Returns the taps and the window (t0, t1)."""
    with zenoh_session([s.endpoint for s in stacks]) as z:
        taps = [TelemetryTap(s.prefix).attach(z) for s in stacks]
        wait_connected(stacks, taps, 30.0)
        with GoalPinger(z, taps, [OFFICE_GOAL, (0.0, 0.0)]):
            time.sleep(settle)
            t0 = time.monotonic()
            time.sleep(duration)
            t1 = time.monotonic()
        for t in taps:
            t.detach()
    for s in stacks:
        s.daemon.stop()
        if s.tap:
            s.tap.stop()
    return taps, t0, t1


def period_errors(
    status: Sequence[tuple[int, dict[str, Any]]], rate: float, t0: float, t1: float
) -> tuple[list[float], int, int]:
    """Cycle period error (s) from consecutive status samples (daemon's own `t` at each cycle
    start, consecutive `loop.cycles` only), gaps skipped, and overruns in the window."""
    errs: list[float] = []
    gaps = 0
    prev: dict[str, Any] | None = None
    first_over: int | None = None
    last_over = 0
    for t_ns, d in status:
        if not t0 <= t_ns / 1e9 <= t1:
            continue
        loop = d.get("loop", {})
        if first_over is None:
            first_over = int(loop.get("overruns", 0))
        last_over = int(loop.get("overruns", 0))
        if prev is not None:
            if loop.get("cycles", 0) - prev["loop"].get("cycles", 0) == 1:
                errs.append(d["t"] - prev["t"] - 1.0 / rate)
            else:
                gaps += 1
        prev = d
    return errs, gaps, last_over - (first_over or 0)


def wire_periods(rows: Sequence[dict[str, Any]], rate: float, burst: float = 0.004) -> list[float]:
    """Cycle period error (s) seen on the wire: host->robot packets closer than `burst` s belong
    to one cycle; error = gap between cycle starts minus the nominal period."""
    starts: list[float] = []
    last = -math.inf
    for r in rows:
        if r["dir"] != "h2r":
            continue
        t = r["t_first"]
        if not starts or t - last > burst:
            starts.append(t)
        last = t
    return [b - a - 1.0 / rate for a, b in itertools.pairwise(starts)]


def counter_delta(
    status: Sequence[tuple[int, dict[str, Any]]], name: str, t0: float, t1: float
) -> int:
    """Increase of `status.loop.<name>` over the window."""
    vals = [int(d.get("loop", {}).get(name, 0)) for t, d in status if t0 <= t / 1e9 <= t1]
    return vals[-1] - vals[0] if vals else 0


def cycle_rate(status: Sequence[tuple[int, dict[str, Any]]], t0: float, t1: float) -> float:
    """Daemon cycles per second over the window, from `status.loop.cycles`."""
    pts = [(d["t"], int(d["loop"]["cycles"])) for t, d in status if t0 <= t / 1e9 <= t1]
    if len(pts) < 2 or pts[-1][0] <= pts[0][0]:
        return math.nan
    return (pts[-1][1] - pts[0][1]) / (pts[-1][0] - pts[0][0])
