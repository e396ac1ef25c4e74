"""The lab's one process launcher, shared by the tests, the benchmarks and the demo: start a
child (``launch``) with its stderr in a log file and its stdout kept for the ready line (the
emulator prints ``PTY <path>`` / ``TCP <host:port>``, linetap and the helpers similar lines),
stop exactly that child (``Launched.stop``: the signal, a wait, SIGKILL if it hangs), the argv
of the emulator and of the daemon, and free loopback ports. One copy, instead of one per test
package and bench."""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

PY = sys.executable


@dataclass
class Launched:
    """One child process and its log (stderr)."""

    name: str
    popen: subprocess.Popen[bytes]
    log: Path

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def text(self) -> str:
        return self.log.read_text(errors="replace")

    def tail(self, n: int = 20) -> str:
        try:
            return "\n".join(self.text().splitlines()[-n:])
        except OSError:
            return ""

    def ready(self, timeout: float, prefix: str = "") -> str | None:
        """Its first stdout line starting with ``prefix`` (see ``read_ready_line``)."""
        return read_ready_line(self.popen, timeout, prefix)

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 10.0) -> int | None:
        """Send ``sig`` to this pid only, wait, SIGKILL if it hangs; the exit code."""
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(5)
        return self.popen.returncode


def launch(
    name: str,
    argv: Sequence[str],
    log: Path,
    *,
    env: dict[str, str] | None = None,
    cwd: Path | None = None,
    nice: int = 0,
    stdout: bool = True,
) -> Launched:
    """Start ``argv`` (stdin closed, stdout piped for the ready line unless ``stdout`` is
    False, stderr appended to ``log``); ``env`` adds to this process's environment, which is
    passed on without NOTIFY_SOCKET (a lab child must not talk to our own systemd)."""
    inherited = {k: v for k, v in os.environ.items() if k != "NOTIFY_SOCKET"}
    full_env = {**inherited, "PYTHONUNBUFFERED": "1", **(env or {})}
    with open(log, "ab") as fh:
        popen = subprocess.Popen(
            list(argv),
            cwd=cwd,
            env=full_env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE if stdout else subprocess.DEVNULL,
            stderr=fh,
            preexec_fn=(lambda: os.nice(nice) and None) if nice else None,
        )
    return Launched(name, popen, log)


def emulator_argv(
    *,
    world: str = "office",
    tcp: str | None = None,
    link: str | Path | None = None,
    seed: int = 1,
    time_scale: float = 1.0,
    baud: int | None = None,
    extra: Sequence[str] = (),
) -> list[str]:
    """``python -m sim_firmware`` on a pty (``link``: a stable symlink to it) or, with ``tcp``
    ("host:port", port 0 = any), a TCP server like MobileSim's."""
    argv = [PY, "-m", "sim_firmware", "--world", world, "--seed", str(seed)]
    argv += ["--time-scale", str(time_scale)]
    argv += ["--tcp", tcp] if tcp is not None else ["--pty"]
    if link is not None:
        argv += ["--link", str(link)]
    if baud:
        argv += ["--baud", str(baud)]
    return argv + list(extra)


def daemon_argv(
    port: str,
    *,
    name: str,
    listen: str,
    time_scale: float = 1.0,
    rate: float | None = None,
    extra: Sequence[str] = (),
) -> list[str]:
    """``python -m bridge run`` on ``port`` (any pyserial URL), Zenoh listening on ``listen``."""
    argv = [PY, "-m", "bridge", "run", "--port", port, "--name", name, "--listen", listen]
    argv += ["--time-scale", str(time_scale)]
    if rate is not None:
        argv += ["--rate", str(rate)]
    return argv + list(extra)


# Under pytest-xdist each worker hands out ports from its own slice of a range below Linux's
# ephemeral ports (32768-60999, where bind(0) and outgoing connections take theirs), in order.
# With ports from bind(0), two workers were given the same port: one test's daemon process was
# still starting when another's in-process daemon bound it, and the first test's e-stop went to
# the second test's daemon. A run-unique offset keeps concurrent runs on one machine apart too.
_XDIST_PORTS = (20000, 32000)
_next_port: list[int] = []


def _probe(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (outside pytest-xdist: the OS picks
    it; in a pytest-xdist worker: the next free one of the worker's own slice, see above)."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    if not worker.startswith("gw"):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            return int(s.getsockname()[1])
    lo, hi = _XDIST_PORTS
    span = (hi - lo) // max(1, int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")))
    base = lo + int(worker[2:]) * span
    if not _next_port:
        run = os.environ.get("PYTEST_XDIST_TESTRUNUID", "") or str(os.getppid())
        _next_port.append(int.from_bytes(run.encode()[-6:], "big") % span)
    for _ in range(span):
        port = base + _next_port[0] % span
        _next_port[0] += 1
        if _probe(port):
            return port
    raise RuntimeError(f"no free port in {base}..{base + span - 1}")


def read_ready_line(p: subprocess.Popen[bytes], timeout: float, prefix: str = "") -> str | None:
    """The first stdout line of ``p`` starting with ``prefix`` (stripped), or None on timeout
    or when the process closes stdout first."""
    assert p.stdout is not None
    fd = p.stdout.fileno()
    end = time.monotonic() + timeout
    buf = b""
    while True:
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            text = line.decode(errors="replace").strip()
            if text.startswith(prefix):
                return text
        left = end - time.monotonic()
        if left <= 0:
            return None
        r, _, _ = select.select([fd], [], [], min(left, 0.1))
        if r:
            chunk = os.read(fd, 4096)
            if not chunk:
                return None
            buf += chunk
