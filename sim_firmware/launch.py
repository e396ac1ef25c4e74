"""Lab helpers shared by the tests, the benchmarks and the demo: free loopback ports and reading
a child process's ready line (the emulator prints ``PTY <path>`` / ``TCP <host:port>``, the
daemon and linetap similar lines). One copy, instead of one per test package."""

from __future__ import annotations

import os
import select
import socket
import subprocess
import time


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (the OS picks it)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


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
