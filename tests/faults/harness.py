"""Real-process harness for the fault tests and the soak bench: emulator, linetap, daemon.

Every process is a real subprocess; readiness and progress are awaited on events (the ready
line on stdout, log lines on stderr, Zenoh status samples) with generous timeouts.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from sim_firmware.launch import PY, daemon_argv, emulator_argv, free_port

REPO = Path(__file__).resolve().parents[2]


def wait_for(pred: Callable[[], Any], timeout: float, what: str, poll: float = 0.01) -> Any:
    """Poll `pred` until truthy; return its value or fail with `what`."""
    deadline = time.monotonic() + timeout
    while True:
        v = pred()
        if v:
            return v
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:.1f} s waiting for {what}")
        time.sleep(poll)


class Proc:
    """A subprocess whose stderr lines are collected (with monotonic arrival time) by a thread,
    for the fault tests' waits on log lines (sim_firmware.launch.Launched keeps a log file).

    `ready` is the first stdout line (the PTY/TCP announcement)."""

    def __init__(
        self,
        name: str,
        argv: Sequence[str],
        *,
        env: dict[str, str] | None = None,
        ready_timeout: float = 20.0,
        wait_ready: bool = True,
        log_dir: Path | None = None,
    ) -> None:
        self.name = name
        self.argv = list(argv)
        full_env = dict(os.environ)
        full_env["PYTHONUNBUFFERED"] = "1"
        if env:
            full_env.update(env)
        self.lines: list[tuple[float, str]] = []
        self.stdout_lines: list[str] = []
        self._lock = threading.Lock()
        self._log = open(log_dir / f"{name}.log", "a") if log_dir else None  # noqa: SIM115
        self.p = subprocess.Popen(
            self.argv,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=REPO,
            env=full_env,
            start_new_session=True,
        )
        self._t_err = threading.Thread(target=self._pump_err, daemon=True)
        self._t_err.start()
        self._t_out = threading.Thread(target=self._pump_out, daemon=True)
        self._t_out.start()
        self.ready = ""
        if wait_ready:
            self.ready = wait_for(
                lambda: self.stdout_lines[0] if self.stdout_lines else self._dead(),
                ready_timeout,
                f"{name} ready line",
            )

    def _dead(self) -> bool:
        """False while running; raises (with its log) once it has exited."""
        if self.p.poll() is not None:
            raise AssertionError(f"{self.name} exited {self.p.returncode}:\n{self.text()[-3000:]}")
        return False

    def _pump_err(self) -> None:
        assert self.p.stderr is not None
        for line in self.p.stderr:
            with self._lock:
                self.lines.append((time.monotonic(), line.rstrip("\n")))
            if self._log:
                self._log.write(line)
                self._log.flush()

    def _pump_out(self) -> None:
        assert self.p.stdout is not None
        for line in self.p.stdout:
            with self._lock:
                self.stdout_lines.append(line.rstrip("\n"))

    @property
    def pid(self) -> int:
        return self.p.pid

    def text(self) -> str:
        with self._lock:
            return "\n".join(line for _, line in self.lines)

    def mark(self) -> int:
        with self._lock:
            return len(self.lines)

    def find(self, pattern: str, since: int = 0) -> tuple[float, str] | None:
        rx = re.compile(pattern)
        with self._lock:
            for t, line in self.lines[since:]:
                if rx.search(line):
                    return t, line
        return None

    def count(self, pattern: str, since: int = 0) -> int:
        rx = re.compile(pattern)
        with self._lock:
            return sum(1 for _, line in self.lines[since:] if rx.search(line))

    def wait_line(self, pattern: str, timeout: float = 15.0, since: int = 0) -> tuple[float, str]:
        hit: tuple[float, str] = wait_for(
            lambda: self.find(pattern, since) or self._dead(), timeout, f"{self.name}: /{pattern}/"
        )
        return hit

    def signal(self, sig: int) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.kill(self.p.pid, sig)

    def stop(self, timeout: float = 5.0) -> int | None:
        if self.p.poll() is None:
            self.signal(signal.SIGTERM)
            try:
                self.p.wait(timeout)
            except subprocess.TimeoutExpired:
                self.signal(signal.SIGKILL)
                self.p.wait(5)
        self._t_err.join(2)
        self._t_out.join(2)
        if self._log:
            self._log.close()
            self._log = None
        return self.p.returncode


def start_emulator(
    link: Path | None = None,
    *,
    tcp: bool = False,
    world: str = "office",
    time_scale: float = 1.0,
    seed: int = 1,
    extra: Sequence[str] = (),
    log_dir: Path | None = None,
    name: str = "sim",
) -> Proc:
    argv = emulator_argv(
        world=world,
        tcp="127.0.0.1:0" if tcp else None,
        link=None if tcp else link,
        seed=seed,
        time_scale=time_scale,
        extra=extra,
    )
    return Proc(name, argv, log_dir=log_dir)


def start_tap(
    robot: str,
    *,
    link: Path | None = None,
    tcp: bool = False,
    control: Path,
    seed: int = 7,
    log: Path | None = None,
    faults: str | None = None,
    log_dir: Path | None = None,
) -> Proc:
    argv = [PY, "-m", "sim_firmware.linetap", "--robot", robot, "--control", str(control)]
    argv += ["--seed", str(seed)]
    if tcp:
        argv += ["--tcp", "127.0.0.1:0"]
    elif link:
        argv += ["--link", str(link)]
    if log:
        argv += ["--log", str(log)]
    if faults:
        argv += ["--faults", faults]
    return Proc("tap", argv, log_dir=log_dir)


def address(proc: Proc) -> str:
    """Ready line -> what pyserial/the daemon opens: a path or socket://host:port."""
    kind, _, where = proc.ready.partition(" ")
    return f"socket://{where}" if kind == "TCP" else where


def tcp_target(proc: Proc) -> str:
    kind, _, where = proc.ready.partition(" ")
    assert kind == "TCP", proc.ready
    return f"tcp://{where}"


class Rig:
    """Emulator (pty, stable link) -> linetap (stable link) -> daemon, plus a Zenoh session that
    collects every status/nav sample. Times are real seconds at `time_scale` 1."""

    def __init__(
        self,
        tmp: Path,
        *,
        time_scale: float = 1.0,
        seed: int = 1,
        world: str = "office",
        tcp: bool = False,
        daemon_env: dict[str, str] | None = None,
        sim_extra: Sequence[str] = (),
        daemon_extra: Sequence[str] = (),
        tap: bool = True,
        start_daemon: bool = True,
    ) -> None:
        import zenoh

        from bridge.zconf import session_config

        self.tmp = tmp
        self.time_scale = time_scale
        self.tcp = tcp
        self.seed = seed
        self.world = world
        self.sim_extra = list(sim_extra)
        self.sim_link = tmp / "sim"
        self.host_link = tmp / "host"
        self.ctl_path = tmp / "ctl"
        self.zport = free_port()
        self.prefix = "pioneer/faults"
        self.daemon_env = dict(daemon_env or {})  # daemon defaults unless a test overrides
        self.daemon_extra = list(daemon_extra)
        self.procs: list[Proc] = []
        self.sim = self._start_sim()
        self.tap: Proc | None = None
        self.ctl: Any = None
        if tap:
            from sim_firmware.linetap import TapControl

            robot = tcp_target(self.sim) if tcp else str(self.sim_link)
            self.tap = start_tap(
                robot,
                link=None if tcp else self.host_link,
                tcp=tcp,
                control=self.ctl_path,
                seed=seed,
                log=tmp / "packets.csv",
                log_dir=tmp,
            )
            self.procs.append(self.tap)
            self.ctl = TapControl(str(self.ctl_path))
            wait_for(lambda: self.ctl.stats()["robot_connected"], 10, "tap robot side")
        self.port = address(self.tap) if self.tap else address(self.sim)
        self.lock = threading.Lock()
        self.status: list[tuple[float, dict[str, Any]]] = []
        self.nav: list[tuple[float, dict[str, Any]]] = []
        self.odom: list[tuple[float, dict[str, Any]]] = []
        self.daemon: Proc | None = None
        self.session = zenoh.open(
            session_config(connect=[f"tcp/127.0.0.1:{self.zport}"], multicast_scouting=False)
        )
        self._subs = [
            self.session.declare_subscriber(f"{self.prefix}/{k}", self._collector(k))
            for k in ("status", "nav", "odom")
        ]
        if start_daemon:
            self.start_daemon()

    def _start_sim(self) -> Proc:
        extra = [*self.sim_extra, "--pose-log-period", "0.1"]
        p = start_emulator(
            None if self.tcp else self.sim_link,
            tcp=self.tcp,
            world=self.world,
            time_scale=self.time_scale,
            seed=self.seed,
            extra=extra,
            log_dir=self.tmp,
        )
        self.procs.append(p)
        return p

    def restart_sim(self, *, kill: bool = True) -> None:
        """Power-cycle the robot: the emulator process dies and a new one takes the same link."""
        old = self.sim
        if kill:
            old.signal(signal.SIGKILL)
        old.stop()
        with contextlib.suppress(FileNotFoundError):
            self.sim_link.unlink()
        assert not self.tcp, "TCP emulators get a new port on restart"
        self.sim = self._start_sim()

    def _collector(self, key: str) -> Callable[[Any], None]:
        import json

        target = {"status": self.status, "nav": self.nav, "odom": self.odom}[key]

        def cb(sample: Any) -> None:
            msg = json.loads(sample.payload.to_bytes())
            with self.lock:
                target.append((time.monotonic(), msg))

        return cb

    def start_daemon(self, extra: Sequence[str] = (), env: dict[str, str] | None = None) -> Proc:
        argv = daemon_argv(
            self.port,
            name="faults",
            listen=f"tcp/127.0.0.1:{self.zport}",
            time_scale=self.time_scale,
        )
        self.daemon = Proc(
            "daemon",
            argv + self.daemon_extra + list(extra),
            env={**(self.daemon_env or {}), **(env or {})},
            wait_ready=False,
            log_dir=self.tmp,
        )
        self.procs.append(self.daemon)
        return self.daemon

    # --- observation --------------------------------------------------------------------------
    def last_status(self) -> dict[str, Any] | None:
        with self.lock:
            return self.status[-1][1] if self.status else None

    def wait_status(
        self, pred: Callable[[dict[str, Any]], bool], timeout: float, what: str
    ) -> tuple[float, dict[str, Any]]:
        """First status sample (received after this call) satisfying `pred`."""
        with self.lock:
            start = len(self.status)

        def check() -> tuple[float, dict[str, Any]] | None:
            if self.daemon is not None:
                self.daemon._dead()
            with self.lock:
                for t, m in self.status[start:]:
                    if pred(m):
                        return t, m
            return None

        hit: tuple[float, dict[str, Any]] = wait_for(check, timeout, what)
        return hit

    def wait_nav(
        self, pred: Callable[[dict[str, Any]], bool], timeout: float, what: str
    ) -> tuple[float, dict[str, Any]]:
        with self.lock:
            start = len(self.nav)

        def check() -> tuple[float, dict[str, Any]] | None:
            with self.lock:
                for t, m in self.nav[start:]:
                    if pred(m):
                        return t, m
            return None

        hit: tuple[float, dict[str, Any]] = wait_for(check, timeout, what)
        return hit

    def wait_connected(self, timeout: float = 20.0) -> dict[str, Any]:
        return self.wait_status(lambda m: m["link"] == "connected", timeout, "link connected")[1]

    def put(self, key: str, payload: str | bytes) -> None:
        import zenoh

        # BLOCK: a test's command must arrive (the default DROP may shed a large put)
        cc = zenoh.CongestionControl.BLOCK
        self.session.put(f"{self.prefix}/{key}", payload, congestion_control=cc)

    def get(self, key: str, payload: str | bytes | None = None, timeout: float = 5.0) -> Any:
        """One query; returns the decoded JSON of the first ok reply (or the error payload)."""
        import json

        kw: dict[str, Any] = {"timeout": timeout}
        if payload is not None:
            kw["payload"] = payload
        for reply in self.session.get(f"{self.prefix}/{key}", **kw):
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_bytes())
            return {"error": reply.err.payload.to_bytes().decode(errors="replace")}
        return None

    def goal(self, x: float, y: float) -> dict[str, Any]:
        import json

        r = self.get("goal", json.dumps({"x": x, "y": y}))
        assert r and r.get("accepted"), r
        return dict(r)

    def true_poses(self, since: int = 0) -> list[tuple[float, float, float, float]]:
        """(wall time, sim t, x, y) from the emulator's TRUE_POSE log lines."""
        rx = re.compile(r"TRUE_POSE t=([-\d.]+) x=([-\d.]+) y=([-\d.]+)")
        out = []
        with self.sim._lock:
            for t, line in self.sim.lines[since:]:
                m = rx.search(line)
                if m:
                    out.append((t, float(m[1]), float(m[2]), float(m[3])))
        return out

    def robot_stopped_after(self, t0: float, window: float = 0.3) -> float | None:
        """Wall time of the first TRUE_POSE after `t0` from which the pose stays put for
        `window` s of pose lines (None if not yet)."""
        poses = [p for p in self.true_poses() if p[0] >= t0]
        for i, (t, _, x, y) in enumerate(poses):
            later = [p for p in poses[i:] if p[0] <= t + window]
            if poses[-1][0] < t + window:
                return None
            if all(abs(p[2] - x) < 1e-4 and abs(p[3] - y) < 1e-4 for p in later):
                return t
        return None

    def close(self) -> None:
        for s in self._subs:
            with contextlib.suppress(Exception):
                s.undeclare()
        with contextlib.suppress(Exception):
            self.session.close()
        if self.ctl is not None:
            with contextlib.suppress(Exception):
                self.ctl.close()
        for p in reversed(self.procs):
            p.stop()


SENDER = r"""
import sys, time, zenoh
from bridge.zconf import session_config
endpoint, key, payload, rate, count = sys.argv[1:6]
s = zenoh.open(session_config(connect=[endpoint]))
pub = s.declare_publisher(key)
deadline = time.monotonic() + 10.0  # the first put only once the daemon's subscriber matches
while not pub.matching_status.matching and time.monotonic() < deadline:
    time.sleep(0.005)
print("SENDING", flush=True)
n, period = 0, 1.0 / float(rate)
while int(count) < 0 or n < int(count):
    pub.put(payload)
    n += 1
    print(f"PUT {time.monotonic():.6f}", file=sys.stderr, flush=True)
    time.sleep(period)
pub.undeclare()
s.close()
"""


def start_sender(rig: Rig, key: str, payload: str, rate: float, count: int = -1) -> Proc:
    """A separate process (a remote operator) putting `payload` on `key` at `rate` Hz."""
    argv = [PY, "-c", SENDER, f"tcp/127.0.0.1:{rig.zport}", f"{rig.prefix}/{key}", payload]
    return Proc("sender", [*argv, str(rate), str(count)], log_dir=rig.tmp)


def last_put(sender: Proc) -> float:
    with sender._lock:
        ts = [float(line.split()[1]) for _, line in sender.lines if line.startswith("PUT ")]
    return ts[-1]
