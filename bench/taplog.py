"""Reading linetap's per-packet CSV log: SIP -> command latency and wire periods."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from protocol.sip import SIP_IDS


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
