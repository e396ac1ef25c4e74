"""Real processes for the acceptance tests: the emulator (`python -m sim_firmware`) and the daemon
(`python -m bridge run`), plus a Zenoh test session and helpers that wait on events."""

from __future__ import annotations

import json
import queue
import re
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh
from pydantic import BaseModel

from bridge.messages import GoalReply, Info, Nav, Odom, Sonar, Status
from bridge.zconf import client_config
from sim_firmware.launch import Launched, daemon_argv, emulator_argv, launch

Proc = Launched  # the lab's one launcher (sim_firmware/launch.py)
SIP_TIMEOUT = 5.0  # simulated s: the daemons' link.sip_timeout above time scale 1


def start_sim(
    tmp: Path,
    *,
    mode: str,
    scale: float,
    seed: int = 1,
    extra: tuple[str, ...] = (),
    world: str = "office",
) -> tuple[Proc, str]:
    """Start the emulator; returns it and the port URL for the daemon."""
    log = tmp / f"sim-{mode}-{time.monotonic_ns()}.log"
    argv = emulator_argv(
        world=world,
        tcp="127.0.0.1:0" if mode != "pty" else None,
        seed=seed,
        time_scale=scale,
        extra=extra,
    )
    p = launch("sim", argv, log)
    line = p.ready(20.0) or ""
    m = re.fullmatch(r"(PTY|TCP) (\S+)", line)
    if m is None:
        p.popen.kill()
        raise RuntimeError(f"emulator did not get ready: {line!r}\n{log.read_text()}")
    url = m.group(2) if m.group(1) == "PTY" else f"socket://{m.group(2)}"
    return p, url


def start_daemon(
    tmp: Path,
    *,
    port: str,
    endpoint: str,
    scale: float,
    name: str = "t1",
    rate: float = 10.0,
    env: dict[str, str] | None = None,
    extra: tuple[str, ...] = (),
) -> Proc:
    """The daemon process. Above time scale 1 its SIP timeout is SIP_TIMEOUT simulated s unless
    ``env`` says otherwise: the default 1 s is 0.2 real s at scale 5, a stall a loaded box
    produces (a link loss in the middle of a telemetry test). Link-loss detection itself is
    tested at scale 1 (tests/faults) or through a read error (an unplugged pty)."""
    if scale > 1:
        env = {"PIONEER_BRIDGE_LINK_SIP_TIMEOUT": f"{SIP_TIMEOUT:g}", **(env or {})}
    argv = daemon_argv(port, name=name, listen=endpoint, time_scale=scale, rate=rate, extra=extra)
    return launch(f"daemon-{name}", argv, tmp / f"daemon-{name}.log", env=env, stdout=False)


T = Any


@dataclass
class Watcher:
    """Test-side Zenoh session collecting every telemetry key of one robot."""

    session: zenoh.Session
    prefix: str
    q: dict[str, queue.SimpleQueue[bytes]] = field(default_factory=dict)
    latest: dict[str, Any] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    history: dict[str, list[Any]] = field(default_factory=dict)
    _subs: list[Any] = field(default_factory=list)

    MODELS: Any = None

    def __post_init__(self) -> None:
        models: dict[str, type[BaseModel]] = {
            "odom": Odom,
            "sonar": Sonar,
            "status": Status,
            "nav": Nav,
        }
        self.MODELS = models
        for key in models:
            self.q[key] = queue.SimpleQueue()
            self.counts[key] = 0
            self._subs.append(
                self.session.declare_subscriber(f"{self.prefix}/{key}", self._cb(key))
            )

    def _cb(self, key: str) -> Callable[[zenoh.Sample], None]:
        def cb(sample: zenoh.Sample) -> None:
            self.q[key].put(sample.payload.to_bytes())

        return cb

    def pump(self) -> None:
        for key, q in self.q.items():
            while True:
                try:
                    raw = q.get_nowait()
                except queue.Empty:
                    break
                msg = self.MODELS[key].model_validate_json(raw)
                self.latest[key] = msg
                self.history.setdefault(key, []).append(msg)
                self.counts[key] += 1

    def wait_for(self, pred: Callable[[Watcher], bool], timeout: float, what: str = "") -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.pump()
            try:
                if pred(self):
                    return
            except (KeyError, AttributeError):
                pass
            time.sleep(0.005)
        raise AssertionError(f"timed out waiting for {what or pred}; latest: {self.latest}")

    @property
    def status(self) -> Status:
        return self.latest["status"]  # type: ignore[no-any-return]

    @property
    def odom(self) -> Odom:
        return self.latest["odom"]  # type: ignore[no-any-return]

    @property
    def nav(self) -> Nav:
        return self.latest["nav"]  # type: ignore[no-any-return]

    def put(self, key: str, body: dict[str, Any] | None = None) -> None:
        self.session.put(f"{self.prefix}/{key}", json.dumps(body or {}))

    def goal(self, x: float, y: float, tolerance: float | None = None) -> GoalReply:
        body: dict[str, float] = {"x": x, "y": y}
        if tolerance is not None:
            body["tolerance"] = tolerance
        for r in self.session.get(f"{self.prefix}/goal", payload=json.dumps(body), timeout=5.0):
            assert r.ok is not None
            return GoalReply.model_validate_json(r.ok.payload.to_bytes())
        raise AssertionError("no reply from the goal queryable")

    def info(self) -> Info:
        for r in self.session.get(f"{self.prefix}/info", timeout=5.0):
            assert r.ok is not None
            return Info.model_validate_json(r.ok.payload.to_bytes())
        raise AssertionError("no reply from the info queryable")

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()


@contextmanager
def watcher(endpoint: str, prefix: str) -> Iterator[Watcher]:
    with zenoh.open(client_config([endpoint])) as session:
        w = Watcher(session, prefix)
        try:
            yield w
        finally:
            w.close()


def true_poses(sim_log: str) -> list[tuple[float, float, float]]:
    """(t, x, y) from the emulator's TRUE_POSE log lines."""
    pat = re.compile(r"TRUE_POSE t=(\S+) x=(\S+) y=(\S+)")
    return [(float(a), float(b), float(c)) for a, b, c in pat.findall(sim_log)]
