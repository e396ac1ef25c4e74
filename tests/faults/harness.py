"""Real-process harness for the fault tests and the soak bench: emulator, linetap, daemon.

Every process is a real subprocess; readiness and progress are awaited on events (the ready
line on stdout, log lines on stderr, Zenoh status samples) with generous timeouts.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
PY = sys.executable


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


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
    """A subprocess whose stderr lines are collected (with monotonic arrival time) by a thread.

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
    argv = [PY, "-m", "sim_firmware", "--world", world, "--seed", str(seed)]
    argv += ["--time-scale", str(time_scale)]
    if tcp:
        argv += ["--tcp", "127.0.0.1:0"]
    else:
        argv += ["--pty"] + (["--link", str(link)] if link else [])
    return Proc(name, argv + list(extra), log_dir=log_dir)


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
