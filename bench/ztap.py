"""Zenoh side of a bench: a client session and a tap that records every telemetry sample."""

from __future__ import annotations

import contextlib
import json
import math
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any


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
