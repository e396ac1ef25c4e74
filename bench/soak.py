"""Soak: one simulated hour of goals in generated worlds, a fault every 30 simulated seconds.

Real processes (emulator -> linetap -> daemon, Zenoh session here), time-scaled. Prints goals
reached, faults survived, exceptions, daemon resident memory at start and end, loop-rate
p50/p99, and (at time scale 1) the real 1000 msg/s x 10 s Zenoh flood figures.

    .venv/bin/python -m bench.soak                       # 3600 sim s at x20, flood 10 s
    .venv/bin/python -m bench.soak --sim-seconds 600 --time-scale 10 --flood-seconds 3
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import re
import shutil
import statistics
import sys
import tempfile
import time
import traceback
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sim_firmware.world import World, load_world
from tests.faults.harness import Rig, wait_for
from tests.faults.test_bad_input import BAD_PAYLOADS, PUT_KEYS, measure_flood

POSE_RX = re.compile(
    r"TRUE_POSE t=\S+ x=(\S+) y=(\S+) th=(\S+) odom_x=(\S+) odom_y=(\S+) odom_th=(\S+)"
)
WORLD_EVERY = 600.0  # sim s per generated world (each change is an emulator power cycle)
FAULT_KINDS = (
    "unplug", "checksum10", "garbage", "dup_delay", "sip_silence",
    "bad_input", "teleop_deadman", "estop", "robot_silent", "power_cycle",
)  # fmt: skip


def make_worlds(n: int, seed: int, out: Path) -> list[tuple[str, World]]:
    """`n` seeded worlds from sim_firmware.lab.worldgen (bundled worlds if it is not available)."""
    worlds: list[tuple[str, World]] = []
    try:
        from sim_firmware.lab.worldgen import generate_world

        for i in range(n):
            w = generate_world(seed=seed + i)
            path = out / f"world{i}.json"
            path.write_text(w.to_json())
            worlds.append((str(path), w))
    except ImportError:
        print("sim_firmware.lab.worldgen not available: using the bundled worlds", file=sys.stderr)
        names = itertools.cycle(("office", "corridor", "empty"))
        worlds = [(name, load_world(name)) for name in itertools.islice(names, n)]
    return worlds


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return math.nan


@dataclass
class Soak:
    rig: Rig
    worlds: list[tuple[str, World]]
    k: float  # time scale
    fault_every: float
    sim_seconds: float
    world_i: int = 0
    to_goal: bool = True  # next goal: the world's goal (True) or its start
    results: Counter[str] = field(default_factory=Counter)
    faults: Counter[str] = field(default_factory=Counter)
    survived: int = 0
    failed: list[str] = field(default_factory=list)
    seen_results: set[str] = field(default_factory=set)
    goal_sent_at: float = -math.inf
    estop: bool = False
    pending: list[tuple[float, Callable[[], None]]] = field(default_factory=list)
    kinds: list[str] = field(default_factory=lambda: list(FAULT_KINDS))
    rss: list[tuple[float, float]] = field(default_factory=list)  # (sim s, MB)
    backoffs: int = 0  # contact recoveries (operator teleop away from a wall)

    def wall(self, sim_s: float) -> float:
        return sim_s / self.k

    # --- goals ------------------------------------------------------------------------------
    def _odom_goal(self, gx: float, gy: float) -> tuple[float, float] | None:
        """World point -> the daemon's odometry frame, from the emulator's latest TRUE_POSE."""
        with self.rig.sim._lock:
            lines = [line for _, line in self.rig.sim.lines[-50:]]
        for line in reversed(lines):
            m = POSE_RX.search(line)
            if m:
                x, y, th, ox, oy, oth = (float(v) for v in m.groups())
                dx, dy, a = gx - x, gy - y, oth - th
                return ox + dx * math.cos(a) - dy * math.sin(a), oy + dx * math.sin(a) + dy * (
                    math.cos(a)
                )
        return None

    def manage_goals(self) -> None:
        rig = self.rig
        with rig.lock:
            nav = rig.nav[-1][1] if rig.nav else None
            st = rig.status[-1][1] if rig.status else None
        if nav is None or st is None:
            return
        res = nav.get("last_result")
        if res and res["id"] not in self.seen_results:
            self.seen_results.add(res["id"])
            self.results[res["outcome"]] += 1
            if res["outcome"] == "reached":
                self.to_goal = not self.to_goal
        if (
            nav["state"] == "idle"
            and st["link"] == "connected"
            and st["mode"] not in ("estop", "teleop")
            and time.monotonic() - self.goal_sent_at > 0.5
        ):
            w = self.worlds[self.world_i][1]
            target = (w.goal or (0.0, 0.0)) if self.to_goal else w.start[:2]
            g = self._odom_goal(*target)
            if g is None:
                return
            r = rig.get("goal", json.dumps({"x": g[0], "y": g[1]}))
            self.goal_sent_at = time.monotonic()
            if not (r and r.get("accepted")):
                reason = str(r and r.get("reason"))
                self.results["refused:" + reason[:40]] += 1
                self.back_off(reason)

    def back_off(self, reason: str) -> None:
        """What an operator does when goals are refused on contact: teleop away from it."""
        if "bumper" not in reason and "stall" not in reason:
            return
        v = 0.15 if "rear" in reason else -0.15
        self.backoffs += 1
        for i in range(4):
            self.later(0.3 * i, lambda: self.rig.put("cmd/vel", json.dumps({"v": v, "w": 0.0})))

    # --- faults -------------------------------------------------------------------------------
    def later(self, sim_s: float, fn: Callable[[], None]) -> None:
        self.pending.append((time.monotonic() + self.wall(sim_s), fn))

    def fault(self, name: str) -> None:
        rig, ctl = self.rig, self.rig.ctl
        self.faults[name] += 1
        if name == "unplug":
            ctl.unplug(self.wall(3.0))
        elif name == "checksum10":
            ctl.set("both", checksum=0.1)
            self.later(10, ctl.clear)
        elif name == "garbage":
            ctl.set("r2h", garbage=0.1, bitflip=0.05, truncate=0.05)
            self.later(10, ctl.clear)
        elif name == "dup_delay":
            ctl.set("r2h", duplicate=0.1, delay_p=0.1, delay_extra=self.wall(0.05))
            self.later(10, ctl.clear)
        elif name == "sip_silence":
            ctl.set("r2h", drop=1.0)
            self.later(3, ctl.clear)
        elif name == "robot_silent":
            ctl.robot(False)
            self.later(3, lambda: ctl.robot(True))
        elif name == "bad_input":
            for key in PUT_KEYS:
                for p in BAD_PAYLOADS.values():
                    rig.put(key, p)
            r = rig.get("goal", b'{"x": NaN}')
            assert r and r["accepted"] is False, r
        elif name == "teleop_deadman":
            for _ in range(3):
                rig.put("cmd/vel", json.dumps({"v": 0.2, "w": 0.3}))
            # ... and the sender goes silent: the dead-man must end teleop
        elif name == "estop":
            rig.put("cmd/estop", json.dumps({"action": "engage"}))
            self.later(2, lambda: rig.put("cmd/estop", json.dumps({"action": "clear"})))
        elif name == "power_cycle":
            self.world_i = (self.world_i + 1) % len(self.worlds)
            rig.world = self.worlds[self.world_i][0]
            self.to_goal = True
            rig.restart_sim()
        else:
            raise ValueError(name)

    def run(self) -> None:
        rot_kinds = [k for k in self.kinds if k != "power_cycle"]  # power_cycle: on world change
        rotation = itertools.cycle(rot_kinds) if rot_kinds else None
        t0 = time.monotonic()
        next_fault = self.fault_every
        next_world = WORLD_EVERY if "power_cycle" in self.kinds else math.inf
        next_rss = 0.0
        current: tuple[str, float] | None = None  # fault awaiting recovery, deadline
        while True:
            sim = (time.monotonic() - t0) * self.k
            if sim >= self.sim_seconds:
                break
            now = time.monotonic()
            for item in [p for p in self.pending if p[0] <= now]:
                self.pending.remove(item)
                item[1]()
            if current is not None:
                name, deadline = current
                st = self.rig.last_status()
                ok = (
                    not self.pending
                    and st is not None
                    and st["link"] == "connected"
                    and st["mode"] != "estop"
                )
                if ok:
                    self.survived += 1
                    current = None
                elif now > deadline:
                    self.failed.append(f"{name} at sim {sim:.0f} s: {st and st['link_detail']}")
                    current = None
            if sim >= next_rss and self.rig.daemon is not None:
                self.rss.append((sim, rss_mb(self.rig.daemon.pid)))
                next_rss += 60.0
            if sim >= next_fault:
                next_fault += self.fault_every
                if sim >= next_world:
                    name = "power_cycle"
                    next_world += WORLD_EVERY
                elif rotation is not None:
                    name = next(rotation)
                else:
                    continue
                if current is not None:
                    self.failed.append(f"{current[0]}: not recovered before the next fault")
                self.fault(name)
                # recovered = connected and not e-stopped within 20 sim s (or 10 wall s)
                current = (name, time.monotonic() + max(self.wall(20.0), 10.0))
            self.manage_goals()
            if self.rig.daemon is not None:
                self.rig.daemon._dead()
            time.sleep(0.02)


def loop_stats(status: list[tuple[float, dict[str, Any]]]) -> tuple[float, float, float]:
    """Loop rate (sim Hz) per 1 sim s window: p50 and p1 (the slow tail), and cycle p99 (ms)."""
    ts = [m["t"] for _, m in status if m["link"] == "connected"]
    periods = [b - a for a, b in itertools.pairwise(ts) if 0 < b - a < 1.0]
    rates: list[float] = []
    if ts:
        start, prev = ts[0], ts[0]
        window: list[float] = []
        for t in ts:
            if t - prev > 0.5:  # link was down in between: start a new window
                start, window = t, []
            elif t - start >= 1.0:
                rates.append(len(window) / (t - start))
                start, window = t, []
            window.append(t)
            prev = t
    if not rates or not periods:
        return math.nan, math.nan, math.nan
    q = statistics.quantiles(rates, n=100)
    p99_period = statistics.quantiles(periods, n=100)[98] * 1000
    return statistics.median(rates), q[0], p99_period


def count_exceptions(rig: Rig) -> int:
    n = 0
    for p in rig.procs:
        with p._lock:
            n += sum(1 for _, line in p.lines if "Traceback" in line)
    return n


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--sim-seconds", type=float, default=3600.0)
    ap.add_argument("--time-scale", type=float, default=20.0)
    ap.add_argument("--fault-every", type=float, default=30.0, help="simulated seconds")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--flood-seconds", type=float, default=10.0, help="0 = skip the flood")
    ap.add_argument("--flood-rate", type=float, default=1000.0)
    ap.add_argument("--keep", action="store_true", help="keep the logs folder")
    ap.add_argument(
        "--faults",
        default=",".join(FAULT_KINDS),
        help="comma-separated fault kinds to rotate through ('' = none); power_cycle also "
        f"changes the world every {WORLD_EVERY:g} sim s",
    )
    a = ap.parse_args(argv)

    tmp = Path(tempfile.mkdtemp(prefix="soak-"))
    n_worlds = max(1, math.ceil(a.sim_seconds / WORLD_EVERY))
    worlds = make_worlds(n_worlds, a.seed, tmp)
    print(
        f"soak: {a.sim_seconds:.0f} sim s at x{a.time_scale:g} "
        f"(~{a.sim_seconds / a.time_scale:.0f} s wall), fault every {a.fault_every:g} sim s, "
        f"{n_worlds} worlds, logs {tmp}",
        flush=True,
    )
    rig = Rig(tmp, time_scale=a.time_scale, seed=a.seed, world=worlds[0][0])
    crashed = ""
    try:
        rig.wait_connected(30)
        assert rig.daemon is not None
        wait_for(lambda: len(rig.status) > 20, 20, "warm-up")
        rss0 = rss_mb(rig.daemon.pid)
        kinds = [k for k in a.faults.split(",") if k]
        unknown = set(kinds) - set(FAULT_KINDS)
        if unknown:
            ap.error(f"unknown fault kinds {sorted(unknown)}; known: {', '.join(FAULT_KINDS)}")
        soak = Soak(rig, worlds, a.time_scale, a.fault_every, a.sim_seconds, kinds=kinds)
        t_start = time.monotonic()
        try:
            soak.run()
        except Exception:
            crashed = traceback.format_exc()
        wall = time.monotonic() - t_start
        alive = rig.daemon.p.poll() is None
        rss1 = rss_mb(rig.daemon.pid) if alive else math.nan
        with rig.lock:
            status = list(rig.status)
        p50, p1, p99_ms = loop_stats(status)
        last = status[-1][1] if status else {}
        n_faults = sum(soak.faults.values())
        print(f"wall time            {wall:.0f} s for {a.sim_seconds:.0f} sim s")
        print(f"goals                {dict(soak.results)}")
        print(f"goals reached        {soak.results['reached']}")
        print(f"contact back-offs    {soak.backoffs} (goal refused on bumper/stall: teleop away)")
        print(f"faults injected      {n_faults} {dict(soak.faults)}")
        print(f"faults survived      {soak.survived}/{n_faults}")
        for f in soak.failed:
            print(f"  not recovered: {f}")
        print(
            f"exceptions           {count_exceptions(rig)}"
            + (f" + soak: {crashed}" if crashed else "")
        )
        print(f"daemon alive         {alive}")
        print(f"daemon RSS           start {rss0:.1f} MB, end {rss1:.1f} MB, "
              f"growth {rss1 - rss0:+.1f} MB")  # fmt: skip
        half = next((m for t, m in soak.rss if t >= a.sim_seconds / 2), math.nan)
        print(
            f"daemon RSS at half time {half:.1f} MB, growth over the second half "
            f"{rss1 - half:+.1f} MB (a one-off rise is the high-water mark of the first 1 MB "
            f"payloads: Zenoh/JSON buffers, flat afterwards)"
        )
        print("daemon RSS every 5 sim min " + " ".join(f"{m:.0f}" for _, m in soak.rss[::5]))
        print(f"loop rate (sim Hz)   p50 {p50:.2f}, p1 {p1:.2f}; cycle period p99 {p99_ms:.0f} ms")
        print(f"daemon counters      {last.get('errors')}")
    finally:
        rig.close()
    if a.flood_seconds > 0:
        ftmp = tmp / "flood"
        ftmp.mkdir()
        frig = Rig(ftmp, time_scale=1.0, seed=a.seed)
        try:
            fl = measure_flood(frig, a.flood_rate, a.flood_seconds)
            print(
                f"flood                {fl['sent']} bad msgs at {fl['real_rate']:.0f}/s for "
                f"{a.flood_seconds:g} s: loop {fl['loop_hz_base']:.2f} -> {fl['loop_hz_flood']:.2f}"
                f" Hz, SIP->cmd latency p50 {fl['lat_p50_base_ms']:.1f} -> "
                f"{fl['lat_p50_flood_ms']:.1f} ms, p99 {fl['lat_p99_flood_ms']:.1f} ms, "
                f"reject log lines {fl['reject_log_lines']}, still navigating {fl['navigating']}"
            )
        finally:
            frig.close()
    if not a.keep:
        shutil.rmtree(tmp, ignore_errors=True)
    return 1 if crashed else 0


if __name__ == "__main__":
    sys.exit(main())
