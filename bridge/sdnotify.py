"""sd_notify(3) without dependencies: one AF_UNIX datagram to $NOTIFY_SOCKET.

See docs/platform-notes.md, systemd.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Mapping


def notify(state: str, environ: Mapping[str, str] | None = None) -> bool:
    """Send ``state`` (newline-separated KEY=VALUE lines); no-op (False) outside systemd."""
    env = os.environ if environ is None else environ
    addr = env.get("NOTIFY_SOCKET")
    if not addr:
        return False
    if addr[0] == "@":
        addr = "\0" + addr[1:]  # Linux abstract namespace
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC) as s:
            s.connect(addr)
            # never block the control loop: a reader that stops reading fills the queue
            s.send(state.encode(), socket.MSG_DONTWAIT)
    except OSError:  # includes BlockingIOError (queue full) and a vanished socket
        return False
    return True


def watchdog_interval(environ: Mapping[str, str] | None = None) -> float | None:
    """Seconds between WATCHDOG=1 pings (half of WATCHDOG_USEC), or None if not requested."""
    env = os.environ if environ is None else environ
    usec, pid = env.get("WATCHDOG_USEC"), env.get("WATCHDOG_PID")
    if not usec or (pid and int(pid) != os.getpid()):
        return None
    return int(usec) / 2e6


class Notifier:
    """READY/STATUS/STOPPING plus rate-limited WATCHDOG pings, fed from the control loop itself
    so a hung loop stops the pings and systemd restarts the service (wall-clock timing)."""

    def __init__(self, environ: Mapping[str, str] | None = None) -> None:
        self._env = dict(os.environ if environ is None else environ)
        self.enabled = bool(self._env.get("NOTIFY_SOCKET"))
        self.watchdog = watchdog_interval(self._env)
        self._last_ping = 0.0
        self._last_status = ""

    def send(self, state: str) -> bool:
        return self.enabled and notify(state, self._env)

    def ready(self, status: str) -> None:
        self._last_status = status
        self.send(f"READY=1\nSTATUS={status}")

    def status(self, status: str) -> None:
        if status != self._last_status:
            self._last_status = status
            self.send(f"STATUS={status}")

    def stopping(self) -> None:
        self.send("STOPPING=1\nSTATUS=stopping")

    def tick(self) -> None:
        """Call every loop cycle; pings at most every watchdog interval."""
        if self.watchdog is None:
            return
        now = time.monotonic()
        if now - self._last_ping >= self.watchdog:
            self._last_ping = now
            self.send("WATCHDOG=1")
