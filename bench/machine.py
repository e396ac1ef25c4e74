"""What the bench ran on (CPU, load, Python) for every report header, the common CLI flags,
and /proc sampling of a process's CPU time and memory."""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .figures import JSON_TAG, set_variant

CLK_TCK = os.sysconf("SC_CLK_TCK")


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


def cpu_over(pids: dict[str, int], duration: float) -> tuple[dict[str, float], float, float]:
    """Sleep ``duration`` s and measure: (percent of a core per pid, window start, window end)
    on the monotonic clock, for selecting the telemetry of that window."""
    win = CpuWindow(pids)
    win.start()
    t0 = time.monotonic()
    time.sleep(duration)
    t1 = time.monotonic()
    return win.stop(), t0, t1
