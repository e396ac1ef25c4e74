"""Where the time goes between a SIP and its command, inside the daemon (issue 13).

    python -m bench.hot_path [--quick] [--duration S]

The emulator runs as its own process on a loopback TCP port (as MobileSim does); the daemon runs
in this process (``bridge.loop.Daemon`` on a thread, with its Zenoh session), navigating between
the office goal and home. For the run only, timers wrap ``RobotSession.receive`` (SIP bytes ->
robot state), ``Daemon.cycle``, ``ModeMachine.step`` (the navigator) and ``RobotLink.flush``
(the command written), and a ``gc`` callback counts cyclic collections. Per cycle with a fresh
SIP (``time.perf_counter``): decode = ``receive`` of the read that held the SIP; hand-over =
its return to cycle entry (events, schedule); before the step = cycle entry to
``ModeMachine.step`` (requests, contact); step; after the step = limits, command encoding and the
write; total = decode start to the command written. The socket read before the decode and the
kernel's delivery to the emulator are not in it (``bench.latency`` sees those).
"""

from __future__ import annotations

import gc
import json
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from bridge.config import load_config
from bridge.link import RobotLink
from bridge.loop import Daemon
from bridge.modes import ModeMachine
from protocol.session import RobotSession, Sensed
from sim_firmware.launch import emulator_argv, free_port, launch

from .figures import Figure, Stats, emit
from .machine import base_parser, print_header
from .stack import OFFICE_GOAL
from .ztap import zenoh_session

WARMUP_CYCLES = 20
STAGES = (  # (key, name, from stamp, to stamp)
    ("decode", "SIP decode (RobotSession.receive)", "rx", "rx_done"),
    ("handover", "decode -> cycle entry", "rx_done", "cycle"),
    ("pre_step", "cycle entry -> navigator step", "cycle", "s0"),
    ("step", "ModeMachine.step (navigator)", "s0", "s1"),
    ("post_step", "step -> command written (limits, encode, write)", "s1", "w"),
    ("total", "SIP decode start -> command written", "rx", "w"),
)


@contextmanager
def wrapped(
    cls: type, name: str, before: Callable[[], None], after: Callable[[Any], None]
) -> Iterator[None]:
    """``cls.name`` calls ``before()``, the method, then ``after(result)``; restored on exit."""
    orig = getattr(cls, name)

    def timed(self: Any, *a: Any, **k: Any) -> Any:
        before()
        r = orig(self, *a, **k)
        after(r)
        return r

    setattr(cls, name, timed)
    try:
        yield
    finally:
        setattr(cls, name, orig)


class Probe:
    """Stamps of the current cycle; complete cycles (a SIP, a step, a write) in ``rows``."""

    def __init__(self) -> None:
        self.cur: dict[str, float] = {}
        self.rows: list[dict[str, float]] = []
        self.collections: list[tuple[float, float]] = []  # (start, end) of every gc run
        self._gc_start = 0.0
        self._rx = 0.0

    def gc_callback(self, phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            self._gc_start = time.perf_counter()
        else:
            self.collections.append((self._gc_start, time.perf_counter()))

    def hooks(self) -> list[tuple[type, str, Callable[[], None], Callable[[Any], None]]]:
        pc, cur = time.perf_counter, self.cur

        def rx(_: Any = None) -> None:
            self._rx = pc()

        def rx_done(events: Any) -> None:
            if any(isinstance(e, Sensed) for e in events):
                cur.clear()
                cur["rx"], cur["rx_done"] = self._rx, pc()

        def cycle(_: Any = None) -> None:
            cur["cycle"] = pc()

        def cycle_done(_: Any) -> None:
            if all(k in cur for k in ("rx", "s0", "w")):
                self.rows.append(dict(cur))
            cur.clear()

        def s0() -> None:
            cur["s0"] = pc()

        def s1(_: Any) -> None:
            cur["s1"] = pc()

        def flushed(_: Any) -> None:
            if "cycle" in cur and "w" not in cur:
                cur["w"] = pc()

        return [
            (RobotSession, "receive", rx, rx_done),
            (Daemon, "cycle", cycle, cycle_done),
            (ModeMachine, "step", s0, s1),
            (RobotLink, "flush", lambda: None, flushed),
        ]


def run(duration: float, seed: int = 1) -> Probe:
    probe = Probe()
    port, zport = free_port(), free_port()
    tmp = Path(tempfile.mkdtemp(prefix="hot_path-"))
    sim = launch("sim", emulator_argv(tcp=f"127.0.0.1:{port}", seed=seed), tmp / "sim.log")
    try:
        if sim.ready(30) is None:
            raise RuntimeError(f"emulator did not start: {sim.log}")
        ep = f"tcp/127.0.0.1:{zport}"
        cli: dict[str, dict[str, Any]] = {
            "robot": {"port": f"socket://127.0.0.1:{port}", "name": "hot"},
            "zenoh": {"listen": [ep]},
            "state": {"dir": str(tmp)},
        }
        d = Daemon(load_config(environ={}, cli=cli))
        with _hooked(probe):
            t = threading.Thread(target=d.run, name="daemon", daemon=True)
            t.start()
            try:
                with zenoh_session([ep]) as z:
                    end = time.monotonic() + duration
                    while time.monotonic() < end:
                        if d.machine.mode != "navigating":  # office goal <-> home
                            st = d.robot
                            away = st is not None and st.x > 0.5 * OFFICE_GOAL[0]
                            x, y = (0.0, 0.0) if away else OFFICE_GOAL
                            z.put("pioneer/hot/cmd/goal", json.dumps({"x": x, "y": y}))
                        time.sleep(0.5)
            finally:
                d.stop_event.set()
                t.join(10)
    finally:
        sim.popen.terminate()
        sim.popen.wait(10)
    probe.rows = probe.rows[WARMUP_CYCLES:]
    return probe


@contextmanager
def _hooked(probe: Probe) -> Iterator[None]:
    hooks = probe.hooks()
    gc.callbacks.append(probe.gc_callback)
    try:
        with (
            wrapped(*hooks[0]),
            wrapped(*hooks[1]),
            wrapped(*hooks[2]),
            wrapped(*hooks[3]),
        ):
            yield
    finally:
        gc.callbacks.remove(probe.gc_callback)


def main(argv: list[str] | None = None) -> int:
    p = base_parser(__doc__)
    p.add_argument("--duration", type=float, default=None, help="navigating seconds (default 20)")
    a = p.parse_args(argv)
    duration = a.duration or (6.0 if a.quick else 20.0)
    print_header(f"hot path inside the daemon, 10 Hz over TCP, {duration:g} s")
    probe = run(duration)
    rows = probe.rows
    if not rows:
        print("no complete cycles (did the daemon connect?)")
        return 1
    for key, name, a0, a1 in STAGES:
        emit(Figure(f"hot_path.{key}", name, "us", Stats.of([1e6 * (r[a1] - r[a0]) for r in rows])))
    inside = sum(1 for s, _ in probe.collections for r in rows if r["rx"] <= s <= r["w"])
    emit(
        Figure(
            "hot_path.gc",
            "cyclic gc collections between a SIP and its command",
            value=float(inside),
            note=f"{len(probe.collections)} in the whole run, {len(rows)} cycles",
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
