"""Shared bench infrastructure: statistics, machine info, process sampling, subprocess launch.

Every bench script prints human-readable lines and, for `bench.run_all`, one machine-readable
``BENCH-JSON {...}`` line per figure (see `Figure` and `emit`).
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import json
import math
import os
import platform
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sim_firmware.launch import free_port, read_ready_line

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
JSON_TAG = "BENCH-JSON "
CLK_TCK = os.sysconf("SC_CLK_TCK")


# --- statistics --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Stats:
    n: int
    min: float
    median: float
    p99: float
    max: float

    @classmethod
    def of(cls, values: Sequence[float] | np.ndarray) -> Stats:
        a = np.asarray(values, dtype=float)
        a = a[np.isfinite(a)]
        if a.size == 0:
            nan = math.nan
            return cls(0, nan, nan, nan, nan)
        return cls(
            int(a.size),
            float(a.min()),
            float(np.median(a)),
            float(np.percentile(a, 99)),
            float(a.max()),
        )

    def scaled(self, k: float) -> Stats:
        return Stats(self.n, self.min * k, self.median * k, self.p99 * k, self.max * k)

    def fmt(self, unit: str = "", digits: int = 3) -> str:
        def f(x: float) -> str:
            return "nan" if math.isnan(x) else f"{x:.{digits}g}"

        u = f" {unit}" if unit else ""
        return (
            f"min {f(self.min)} / med {f(self.median)} / p99 {f(self.p99)} / max {f(self.max)}"
            f"{u} (n={self.n})"
        )


@dataclass
class Figure:
    """One row of the bench table. `stats` in `unit`; `met` None when there is no target."""

    key: str  # stable id, e.g. "latency.daemon"
    name: str
    unit: str = ""
    stats: Stats | None = None
    value: float | None = None  # scalar figures (a share, a count)
    target: str = ""
    met: bool | None = None
    note: str = ""

    def line(self) -> str:
        body = self.stats.fmt(self.unit) if self.stats else _scalar(self.value, self.unit)
        verdict = {True: "MET", False: "MISSED", None: ""}[self.met]
        tgt = f"  [target {self.target}: {verdict}]" if self.target else ""
        note = f"  ({self.note})" if self.note else ""
        return f"{self.name}: {body}{tgt}{note}"


def _scalar(v: float | None, unit: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:.4g} {unit}".rstrip()


_VARIANT: list[str] = []  # (key suffix, name suffix) of this run, set by set_variant()


def set_variant(nice: int) -> None:
    """Tag every figure of this run (e.g. robot processes at a different niceness)."""
    _VARIANT[:] = [f".nice{nice}", f" [nice {nice}]"] if nice else []


def emit(fig: Figure) -> None:
    """Print the human line and the JSON line run_all collects."""
    if _VARIANT:
        fig = Figure(**{**asdict(fig), "stats": fig.stats})
        fig.key += _VARIANT[0]
        fig.name += _VARIANT[1]
    print(fig.line(), flush=True)
    d = asdict(fig)
    print(JSON_TAG + json.dumps(d, allow_nan=True), flush=True)


def parse_figures(text: str) -> list[Figure]:
    out: list[Figure] = []
    for line in text.splitlines():
        if not line.startswith(JSON_TAG):
            continue
        d = json.loads(line[len(JSON_TAG) :])
        if "key" not in d:
            continue  # the machine line
        st = d.pop("stats", None)
        out.append(Figure(stats=Stats(**st) if st else None, **d))
    return out


# --- machine -----------------------------------------------------------------------------------


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info() -> dict[str, Any]:
    try:
        affinity = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        affinity = os.cpu_count() or 0
    return {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu": cpu_model(),
        "cpus": os.cpu_count(),
        "cpus_usable": affinity,
        "loadavg": [round(x, 2) for x in os.getloadavg()],
        "utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
    }


def machine_line(info: dict[str, Any] | None = None) -> str:
    m = info or machine_info()
    la = " ".join(f"{x:.2f}" for x in m["loadavg"])
    return (
        f"machine: {m['cpu']} x{m['cpus']} ({m['cpus_usable']} usable), {m['platform']}, "
        f"Python {m['python']}, load {la}, {m['utc']} UTC"
    )


def print_header(title: str) -> None:
    print(f"== {title}", flush=True)
    info = machine_info()
    print(machine_line(info), flush=True)
    print(JSON_TAG + json.dumps({"machine": info}), flush=True)


def base_parser(doc: str | None) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=(doc or "").strip().splitlines()[0] if doc else None)
    p.add_argument("--quick", action="store_true", help="short smoke run (seconds, not minutes)")
    p.add_argument(
        "--nice",
        type=int,
        default=0,
        help="niceness of the emulator, linetap and daemon processes (e.g. -10: an onboard "
        "computer where they have priority over other load; negative needs root)",
    )
    return p


def nice_note(nice: int) -> str:
    set_variant(nice)
    return f", robot processes at nice {nice}" if nice else ""


# --- /proc sampling ----------------------------------------------------------------------------


def cpu_seconds(pid: int) -> float:
    """utime + stime of `pid` in seconds (/proc/<pid>/stat fields 14, 15)."""
    raw = Path(f"/proc/{pid}/stat").read_text()
    fields = raw[raw.rindex(")") + 2 :].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def rss_mb(pid: int, field_name: str = "VmRSS") -> float:
    """Resident memory (VmRSS, or VmHWM for the peak) in MiB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field_name + ":"):
            return int(line.split()[1]) / 1024.0
    return math.nan


@dataclass
class CpuWindow:
    """CPU use of processes over a wall-clock window: start(), then stop() -> percent of a core."""

    pids: dict[str, int]
    _t0: float = 0.0
    _c0: dict[str, float] = field(default_factory=dict)

    def start(self) -> None:
        self._t0 = time.monotonic()
        self._c0 = {k: cpu_seconds(p) for k, p in self.pids.items()}

    def stop(self) -> dict[str, float]:
        wall = time.monotonic() - self._t0
        return {k: 100.0 * (cpu_seconds(p) - self._c0[k]) / wall for k, p in self.pids.items()}


# --- ports, processes ----------------------------------------------------------------------------


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


@dataclass
class Proc:
    name: str
    popen: subprocess.Popen[bytes]
    log: Path

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def tail(self, n: int = 20) -> str:
        try:
            return "\n".join(self.log.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""

    def stop(self, timeout: float = 10.0) -> int | None:
        """SIGTERM this process (only this pid), wait, SIGKILL if it hangs."""
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGTERM)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(5)
        return self.popen.returncode


class Fleet:
    """Owns every subprocess a bench starts; stops them all (newest first) on exit."""

    def __init__(self, workdir: Path | None = None, nice: int = 0) -> None:
        self.nice = nice  # niceness of every process started (negative needs CAP_SYS_NICE)
        self.tmp = tempfile.TemporaryDirectory(prefix="pioneer-bench-")
        self.dir = workdir or Path(self.tmp.name)
        self.procs: list[Proc] = []

    def __enter__(self) -> Fleet:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        for p in reversed(self.procs):
            with contextlib.suppress(Exception):
                p.stop()
        self.procs.clear()
        self.tmp.cleanup()

    def spawn(
        self, name: str, argv: Sequence[str], env: dict[str, str] | None = None
    ) -> tuple[Proc, subprocess.Popen[bytes]]:
        log = self.dir / f"{name}.log"
        full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        full_env.pop("NOTIFY_SOCKET", None)
        nice = self.nice
        with open(log, "wb") as fh:
            popen = subprocess.Popen(
                list(argv),
                cwd=ROOT,
                env=full_env,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=fh,
                preexec_fn=(lambda: os.nice(nice) and None) if nice else None,
            )
        proc = Proc(name, popen, log)
        self.procs.append(proc)
        return proc, popen

    def emulator(
        self,
        name: str = "sim",
        *,
        world: str = "office",
        seed: int = 1,
        time_scale: float = 1.0,
        baud: int | None = None,
        link: Path | None = None,
        extra: Sequence[str] = (),
        timeout: float = 30.0,
    ) -> tuple[Proc, str]:
        """Start `python -m sim_firmware --pty`; return it and the pty path it printed."""
        argv = [PY, "-m", "sim_firmware", "--world", world, "--pty", "--seed", str(seed)]
        argv += ["--time-scale", str(time_scale), "--log-level", "WARNING"]
        if link is not None:
            argv += ["--link", str(link)]
        if baud:
            argv += ["--baud", str(baud)]
        argv += list(extra)
        proc, popen = self.spawn(name, argv)
        line = read_ready_line(popen, timeout, prefix="PTY ")
        if line is None:
            raise RuntimeError(f"{name} did not print 'PTY <path>':\n{proc.tail()}")
        return proc, line.split(None, 1)[1].strip()

    def daemon(
        self,
        name: str,
        port: str,
        *,
        listen: Sequence[str],
        connect: Sequence[str] = (),
        rate: float = 10.0,
        switch_baud: int = 0,
        baud: int = 9600,
        env: dict[str, str] | None = None,
    ) -> Proc:
        """Start `python -m bridge run` with a TOML config written for it."""
        toml = "\n".join(
            [
                "[robot]",
                f"name = {json.dumps(name)}",
                f"port = {json.dumps(port)}",
                f"baud = {baud}",
                f"switch_baud = {switch_baud}",
                "[loop]",
                f"rate = {rate}",
                "[zenoh]",
                f"listen = {json.dumps(list(listen))}",
                f"connect = {json.dumps(list(connect))}",
                "[log]",
                'level = "WARNING"',
                "",
            ]
        )
        cfg = self.dir / f"bridge-{name}.toml"
        cfg.write_text(toml)
        argv = [PY, "-m", "bridge", "run", "--config", str(cfg)]
        proc, _ = self.spawn(f"bridge-{name}", argv, env=env)
        return proc

    def linetap(
        self,
        name: str,
        robot_pty: str,
        link: Path,
        log: Path,
        timeout: float = 30.0,
        *,
        tcp: bool = False,
    ) -> tuple[Proc, str]:
        """Start the team's timestamping relay (`sim_firmware.linetap`, no faults) in front of
        the emulator; returns it and the host-side port to give the daemon: a pty path, or with
        ``tcp`` a loopback ``socket://`` URL (the relay as a TCP server, like MobileSim's)."""
        if tcp:
            args = ["--robot", robot_pty, "--tcp", "127.0.0.1:0", "--log", str(log)]
            proc, line = self.module(name, "sim_firmware.linetap", args, "TCP ", timeout)
            return proc, "socket://" + line.split(None, 1)[1].strip()
        args = ["--robot", robot_pty, "--pty", "--link", str(link), "--log", str(log)]
        proc, line = self.module(name, "sim_firmware.linetap", args, "PTY ", timeout)
        return proc, line.split(None, 1)[1].strip()

    def module(
        self, name: str, module: str, args: Sequence[str], ready_prefix: str, timeout: float = 30.0
    ) -> tuple[Proc, str]:
        """Start `python -m <module> <args>`; wait for a stdout line starting with ready_prefix."""
        proc, popen = self.spawn(name, [PY, "-m", module, *args])
        line = read_ready_line(popen, timeout, prefix=ready_prefix)
        if line is None:
            raise RuntimeError(f"{name} not ready ({ready_prefix!r}):\n{proc.tail()}")
        return proc, line


def wait_for(pred: Callable[[], bool], timeout: float, interval: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(interval)
    return pred()


# --- zenoh ---------------------------------------------------------------------------------------


@contextlib.contextmanager
def zenoh_session(connect: Sequence[str], listen: Sequence[str] = ()) -> Iterator[Any]:
    """A peer session with multicast and gossip scouting off and explicit endpoints."""
    import zenoh

    from bridge.zconf import session_config

    s = zenoh.open(session_config(mode="peer", listen=listen, connect=connect))
    try:
        yield s
    finally:
        s.close()


@dataclass
class TelemetryTap:
    """Subscribes to <prefix>/{odom,status}; records receipt time (monotonic ns) and payload."""

    prefix: str
    odom: list[tuple[int, dict[str, Any]]] = field(default_factory=list)
    status: list[tuple[int, dict[str, Any]]] = field(default_factory=list)
    _subs: list[Any] = field(default_factory=list)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def attach(self, session: Any) -> TelemetryTap:
        self._subs.append(session.declare_subscriber(f"{self.prefix}/odom", self._on_odom))
        self._subs.append(session.declare_subscriber(f"{self.prefix}/status", self._on_status))
        return self

    def _on_odom(self, sample: Any) -> None:
        t = time.monotonic_ns()
        d = json.loads(sample.payload.to_bytes())
        att = sample.attachment
        if att is not None:
            d["_attachment"] = att.to_bytes().decode(errors="replace")
        with self._lock:
            self.odom.append((t, d))

    def _on_status(self, sample: Any) -> None:
        t = time.monotonic_ns()
        d = json.loads(sample.payload.to_bytes())
        with self._lock:
            self.status.append((t, d))

    def last_status(self) -> dict[str, Any] | None:
        with self._lock:
            return self.status[-1][1] if self.status else None

    def connected(self) -> bool:
        st = self.last_status()
        return bool(st and st.get("link") == "connected")

    def reset(self) -> None:
        with self._lock:
            self.odom.clear()
            self.status.clear()

    def detach(self) -> None:
        for s in self._subs:
            with contextlib.suppress(Exception):
                s.undeclare()
        self._subs.clear()


def send_goal(session: Any, prefix: str, x: float, y: float) -> None:
    session.put(f"{prefix}/cmd/goal", json.dumps({"x": x, "y": y}))


def fmt_pct(x: float) -> str:
    return "nan" if math.isnan(x) else f"{x:.2f} %"


# --- linetap logs ------------------------------------------------------------------------------

SIP_IDS = frozenset({0x32, 0x33})


def tap_log(path: Path) -> list[dict[str, Any]]:
    from sim_firmware.linetap import read_log

    return read_log(str(path))


def sip_to_command(rows: Sequence[dict[str, Any]]) -> tuple[list[float], int, list[float]]:
    """From a linetap log: seconds from each SIP's last byte leaving the tap towards the host
    (`t_out` of r2h) to the first byte of the next host->robot packet (`t_first` of h2r), the
    count of SIPs no command followed before the next SIP, and the SIP write times."""
    events: list[tuple[float, str]] = []
    for r in rows:
        if r["dir"] == "r2h" and r["id"] in SIP_IDS and r["t_out"] is not None:
            events.append((r["t_out"], "S"))
        elif r["dir"] == "h2r":
            events.append((r["t_first"], "C"))
    events.sort()
    lat: list[float] = []
    sips: list[float] = []
    missed = 0
    last: float | None = None
    for t, kind in events:
        if kind == "S":
            if last is not None:
                missed += 1
            last = t
            sips.append(t)
        elif last is not None:
            lat.append(t - last)
            last = None
    return lat, missed, sips


# --- one robot: emulator (+ linetap) + daemon ---------------------------------------------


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
    d = fleet.daemon(name, port, listen=[ep], connect=connect, rate=rate, baud=baud or 9600)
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
