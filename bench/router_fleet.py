"""A fleet behind one router: N robots (default 16) connect out to `pioneer-router` over mutual
TLS, M operator tools (default 4) connect to it and each subscribe to every robot's odom and
status; then the same N daemons peer-to-peer (each listening on loopback TCP, no ACL, no TLS,
the tools connecting to every daemon directly), for comparison.

    python -m bench.router_fleet [--quick] [--robots N] [--tools M] [--duration S]
    (default 16 robots, 4 tools, 20 s per phase; --quick: 4 robots, 2 tools, 5 s)

Every robot is a real daemon process (`python -m bridge run`) driving the emulator's firmware in
its own process (``sim://office``, time x1, 10 Hz, idle: no goal), so a robot is one process.
Figures per phase: the router's CPU (% of one core), the mean daemon CPU, and telemetry latency:
odom receipt at each tool minus the daemon's own CLOCK_MONOTONIC stamp of the SIP it came from
(the ``t_sip`` attachment), pooled over every robot and tool, plus the spread of the per-robot
medians. Certificates are made at start (the ``dev`` extra's ``cryptography``).
"""

from __future__ import annotations

import contextlib
import json
import os
import statistics
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from sim_firmware.launch import free_port

from .figures import Figure, Stats, emit
from .latency import stamped_latency
from .machine import base_parser, cpu_over, print_header
from .procs import PY, Fleet, Proc, wait_for
from .ztap import TelemetryTap

WARMUP = 2.0
RATE = 10.0


def _toml(sections: dict[str, dict[str, Any]]) -> str:
    lines = []
    for sec, fields in sections.items():
        lines.append(f"[{sec}]")
        lines += [
            f"{k} = {json.dumps(str(v) if isinstance(v, Path) else v)}" for k, v in fields.items()
        ]
    return "\n".join(lines) + "\n"


def _daemon(
    fleet: Fleet, name: str, seed: int, zenoh: dict[str, Any], access: dict[str, Any]
) -> Proc:
    cfg = fleet.dir / f"{name}.toml"
    sections: dict[str, dict[str, Any]] = {
        "robot": {"name": name, "port": f"sim://office?seed={seed}&time_scale=1"},
        "loop": {"rate": RATE},
        "zenoh": zenoh,
        "log": {"level": "WARNING"},
    }
    if access:
        sections["access"] = access
    cfg.write_text(_toml(sections))
    return fleet.spawn(f"bridge-{name}", [PY, "-m", "bridge", "run", "--config", str(cfg)])


@contextlib.contextmanager
def _sessions(confs: Sequence[Any]) -> Iterator[list[Any]]:
    import zenoh

    opened: list[Any] = []
    try:
        for c in confs:
            opened.append(zenoh.open(c))
        yield opened
    finally:
        for s in opened:
            s.close()


def _measure(
    names: list[str],
    daemons: list[Proc],
    router: Proc | None,
    confs: Sequence[Any],
    duration: float,
) -> dict[str, Any]:
    with _sessions(confs) as sessions:
        taps = [[TelemetryTap(f"pioneer/{n}").attach(s) for n in names] for s in sessions]
        every = [t for row in taps for t in row]
        ok = wait_for(lambda: all(t.connected() for t in every), 60.0 + 3.0 * len(names))
        if not ok:
            missing = sorted({t.prefix for t in every if not t.connected()})
            raise RuntimeError(f"no telemetry from {missing}")
        time.sleep(WARMUP)
        pids = {f"d.{i}": p.pid for i, p in enumerate(daemons)}
        pids["tools"] = os.getpid()
        if router is not None:
            pids["router"] = router.pid
        cpu, t0, t1 = cpu_over(pids, duration)
        for t in every:
            t.detach()
    per_robot: list[float] = []
    pooled: list[float] = []
    for i in range(len(names)):
        lat: list[float] = []
        for row in taps:
            lat += stamped_latency(list(row[i].odom), t0, t1)
        pooled += lat
        if lat:
            per_robot.append(statistics.median(lat))
    expected = RATE * duration * len(names) * len(confs)
    d_cpu = [v for k, v in cpu.items() if k.startswith("d.")]
    return {
        "router_cpu": cpu.get("router"),
        "tools_cpu": cpu["tools"],
        "daemon_cpu": sum(d_cpu) / len(d_cpu),
        "latency": Stats.of(pooled).scaled(1e3),
        "per_robot": Stats.of(per_robot).scaled(1e3),
        "delivered": len(pooled) / expected if expected else 0.0,
    }


def run_router(n: int, m: int, duration: float) -> dict[str, Any]:
    from bridge.access import client_tls_json5
    from bridge.zconf import client_config
    from sim_firmware.lab.certs import TestCA

    names = [f"f{i}" for i in range(n)]
    with Fleet() as fleet:
        ca = TestCA(fleet.dir / "pki")
        leaves = {k: ca.issue(k) for k in ["router", "op", *names]}
        ep = f"tls/localhost:{free_port()}"
        rconf = fleet.dir / "router.toml"
        rconf.write_text(
            _toml(
                {
                    "router": {"listen": [ep], "robots": names},
                    "access": {
                        "enabled": True,
                        "auth": "mtls",
                        "operators": ["op"],
                        "tls_root_ca": ca.cert,
                        "tls_certificate": leaves["router"].cert,
                        "tls_private_key": leaves["router"].key,
                    },
                    "log": {"level": "WARNING"},
                }
            )
        )
        router, _ = fleet.module("router", "bridge.router", ["--config", str(rconf)], "ROUTER")
        daemons = [
            _daemon(
                fleet,
                name,
                1 + i,
                {"mode": "client", "listen": [], "connect": [ep]},
                {
                    "enabled": True,
                    "auth": "mtls",
                    "router": "router",
                    "tls_root_ca": ca.cert,
                    "tls_certificate": leaves[name].cert,
                    "tls_private_key": leaves[name].key,
                },
            )
            for i, name in enumerate(names)
        ]
        op = client_tls_json5(ca.cert, leaves["op"].cert, leaves["op"].key)
        confs = [client_config([ep], mode="client", auth=op) for _ in range(m)]
        return _measure(names, daemons, router, confs, duration)


def run_p2p(n: int, m: int, duration: float) -> dict[str, Any]:
    from bridge.zconf import client_config

    names = [f"f{i}" for i in range(n)]
    with Fleet() as fleet:
        eps = [f"tcp/127.0.0.1:{free_port()}" for _ in names]
        daemons = [
            _daemon(fleet, name, 1 + i, {"listen": [eps[i]]}, {}) for i, name in enumerate(names)
        ]
        # a peer's connect retries back off: open the tools once every daemon listens
        ports = [int(ep.rsplit(":", 1)[1]) for ep in eps]
        if not wait_for(lambda: all(_listening(pt) for pt in ports), 60.0 + 3.0 * n, 0.2):
            raise RuntimeError("not every daemon listens")
        confs = [client_config(eps, mode="peer") for _ in range(m)]
        return _measure(names, daemons, None, confs, duration)


def _listening(port: int) -> bool:
    import socket

    with socket.socket() as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) == 0


def _emit_phase(n: int, m: int, tag: str, res: dict[str, Any], how: str) -> None:
    emit(
        Figure(
            f"router_fleet.{n}.{tag}.latency",
            f"{n} robots, {m} tools: odom latency {how} (every robot and tool)",
            "ms",
            res["latency"],
            note=f"per-robot medians {res['per_robot'].fmt('ms')}; delivered "
            f"{100 * res['delivered']:.1f} % of the samples expected; the {m} tools' process "
            f"{res['tools_cpu']:.0f} % of a core",
        )
    )
    emit(
        Figure(
            f"router_fleet.{n}.{tag}.daemon_cpu",
            f"{n} robots ({how}): mean daemon CPU",
            "% of a core",
            value=res["daemon_cpu"],
        )
    )


def main(argv: list[str] | None = None) -> int:
    p = base_parser(__doc__)
    p.add_argument("--robots", type=int, default=None)
    p.add_argument("--tools", type=int, default=None)
    p.add_argument("--duration", type=float, default=None, help="measured seconds per phase")
    a = p.parse_args(argv)
    n = a.robots or (4 if a.quick else 16)
    m = a.tools or (2 if a.quick else 4)
    duration = a.duration or (5.0 if a.quick else 20.0)
    print_header(f"{n} robots behind one router (mTLS + ACL), {m} tools, {duration:g} s per phase")
    r = run_router(n, m, duration)
    emit(
        Figure(
            f"router_fleet.{n}.router_cpu",
            f"{n} robots, {m} tools: router CPU",
            "% of a core",
            value=r["router_cpu"],
            note=f"{m} x {n} x 2 streams at {RATE:g} Hz through it",
        )
    )
    _emit_phase(n, m, "router", r, "through the router")
    _emit_phase(n, m, "p2p", run_p2p(n, m, duration), "peer-to-peer")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
