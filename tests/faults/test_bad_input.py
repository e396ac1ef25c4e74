"""Bad input over Zenoh on every command key and queryable, and a flood, against a live daemon."""

from __future__ import annotations

import json
import statistics
import time
from typing import Any

import pytest

from sim_firmware.linetap import read_log

from .harness import Rig, wait_for

BAD_PAYLOADS: dict[str, bytes] = {
    "invalid json": b'{"x": 1, ',
    "binary": bytes(range(256)),
    "empty object": b"{}",
    "array": b"[1, 2]",
    "wrong types": b'{"x": "one", "y": [2], "v": "fast", "w": {}, "action": 5}',
    "missing field": b'{"x": 1.0}',
    "nan": b'{"x": NaN, "y": 1.0, "v": NaN, "w": 0.0}',
    "infinity": b'{"x": Infinity, "y": -Infinity, "v": Infinity, "w": 0}',
    "overflow": b'{"x": 1e400, "y": 1, "v": 1e400, "w": 0}',
    "huge ints": b'{"x": ' + b"9" * 5000 + b', "y": 1, "v": 1, "w": 1}',
    "unknown field": b'{"x": 1, "y": 1, "v": 0, "w": 0, "action": "engage", "extra": true}',
    "huge payload": b'{"x": 1, "y": 1, "pad": "' + b"A" * (1 << 20) + b'"}',
}
PUT_KEYS = ("cmd/goal", "cmd/vel", "cmd/estop")


def _alive(rig: Rig) -> dict[str, Any]:
    assert rig.daemon is not None
    rig.daemon._dead()
    info = rig.get("info")
    assert info and info["name"] == "faults", info
    st = rig.last_status()
    assert st is not None
    return st


def test_bad_payloads_rejected_with_reason(direct_rig: Rig) -> None:
    rig = direct_rig
    rig.wait_connected()
    st0 = _alive(rig)
    # queryable: every bad goal gets a reply saying why
    for name, payload in BAD_PAYLOADS.items():
        r = rig.get("goal", payload, timeout=10)
        assert r is not None and r.get("accepted") is False, (name, r)
        assert r.get("reason"), (name, r)
    # info ignores its payload and still answers
    assert rig.get("info", BAD_PAYLOADS["binary"])["name"] == "faults"
    n_before = rig.daemon.count(r"rejected") if rig.daemon else 0
    for key in PUT_KEYS:
        for payload in BAD_PAYLOADS.values():
            rig.put(key, payload)
    rig.put("cmd/stop", BAD_PAYLOADS["invalid json"])  # a malformed stop still stops
    expected = len(PUT_KEYS) * len(BAD_PAYLOADS) + 1 + len(BAD_PAYLOADS)
    _, st = rig.wait_status(
        lambda m: m["errors"]["bad_commands"] - st0["errors"]["bad_commands"] >= expected - 3,
        15,
        "bad_commands counter",
    )
    assert st["mode"] == "stopped" and not st["estop"], st
    assert rig.daemon is not None
    assert rig.daemon.count(r"rejected", n_before) >= 1
    line = rig.daemon.find(r"rejected cmd/vel")
    assert line is not None and ("v" in line[1] or "payload" in line[1]), line
    print(
        f"\nbad input: bad_commands +{st['errors']['bad_commands'] - st0['errors']['bad_commands']}"
        f", example log: {line[1].split(': ', 1)[-1][:120]!r}"
    )
    # and it still works: a good goal is accepted
    rig.goal(1.0, 0.0)
    assert "Traceback" not in rig.daemon.text()


def test_goal_outside_geofence_rejected(direct_rig: Rig) -> None:
    rig = direct_rig
    rig.wait_connected()
    for x, y in ((1e6, 0.0), (-1e300, 1e300), (500.0, -500.0)):
        r = rig.get("goal", json.dumps({"x": x, "y": y}))
        assert r is not None and r["accepted"] is False and "fence" in (r["reason"] or ""), r
    rig.goal(5.0, 5.5)  # inside nav.geofence (default 100 m)


def _loop_rate(samples: list[tuple[float, dict[str, Any]]]) -> float:
    (_, a), (_, b) = samples[0], samples[-1]
    return (b["loop"]["cycles"] - a["loop"]["cycles"]) / max(b["t"] - a["t"], 1e-9)


def sip_to_command_latency(rows: list[dict[str, Any]], t0: float, t1: float) -> list[float]:
    """For each robot->host SIP in [t0, t1], delay until the next host->robot packet starts
    (the loop ticks right after each SIP and sends its motion command; §2.5 SIP cycle).
    SIPs followed by no command within 80 ms (a cycle that sent nothing) are left out."""
    sips = [r["t_last"] for r in rows if r["dir"] == "r2h" and r["id"] in (0x32, 0x33)]
    cmds = sorted(r["t_first"] for r in rows if r["dir"] == "h2r")
    out: list[float] = []
    j = 0
    for t in sips:
        if not t0 <= t <= t1:
            continue
        while j < len(cmds) and cmds[j] < t:
            j += 1
        if j < len(cmds) and cmds[j] - t < 0.08:
            out.append(cmds[j] - t)
    return out


def flood(rig: Rig, rate: float, seconds: float) -> int:
    """Put `rate` messages/s of rotating bad payloads on the command keys; returns count."""
    payloads = [p for k, p in BAD_PAYLOADS.items() if k != "huge payload"]
    keys = [f"{rig.prefix}/{k}" for k in PUT_KEYS]
    pubs = [rig.session.declare_publisher(k) for k in keys]
    n = 0
    t0 = time.monotonic()
    try:
        while True:
            now = time.monotonic()
            if now - t0 >= seconds:
                break
            due = int((now - t0) * rate)
            while n < due:
                pubs[n % len(pubs)].put(payloads[n % len(payloads)])
                n += 1
            time.sleep(0.001)
    finally:
        for p in pubs:
            p.undeclare()
    return n


def measure_flood(rig: Rig, rate: float, seconds: float) -> dict[str, Any]:
    rig.wait_connected()
    rig.goal(5.0, 5.5)
    rig.wait_nav(lambda m: m["state"] == "navigating", 10, "navigating")
    t_base = time.monotonic()
    wait_for(lambda: time.monotonic() - t_base > 2.0, 5, "baseline window")
    t_f0 = time.monotonic()
    assert rig.daemon is not None
    mark = rig.daemon.mark()
    n = flood(rig, rate, seconds)
    t_f1 = time.monotonic()
    wait_for(lambda: rig.status and rig.status[-1][0] > t_f1 + 0.5, 5, "status after the flood")
    with rig.lock:
        base = [s for s in rig.status if t_base <= s[0] < t_f0]
        during = [s for s in rig.status if t_f0 + 0.2 <= s[0] <= t_f1]
    rows = read_log(str(rig.tmp / "packets.csv"))
    lat_base = sip_to_command_latency(rows, t_base, t_f0)
    lat_flood = sip_to_command_latency(rows, t_f0 + 0.2, t_f1)
    p99 = statistics.quantiles(lat_flood, n=100)[98] if len(lat_flood) > 2 else float("nan")
    log_lines = rig.daemon.count(r"rejected", mark)
    st = rig.last_status()
    assert st is not None
    return {
        "sent": n,
        "real_rate": n / (t_f1 - t_f0),
        "loop_hz_base": _loop_rate(base),
        "loop_hz_flood": _loop_rate(during),
        "lat_p50_base_ms": statistics.median(lat_base) * 1000,
        "lat_p50_flood_ms": statistics.median(lat_flood) * 1000,
        "lat_p99_flood_ms": p99 * 1000,
        "reject_log_lines": log_lines,
        "link_connected": st["link"] == "connected",
        "navigating": st["mode"] == "navigating",
    }


@pytest.mark.serial  # 1 kHz of puts + the daemon's p99: not beside another worker's robots
def test_flood_keeps_loop_rate(rig: Rig) -> None:
    f = measure_flood(rig, 1000.0, 3.0)  # the soak bench runs the full 10 s
    print(
        "\nflood: "
        + ", ".join(f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}" for k, v in f.items())
    )
    assert f["real_rate"] > 800, f
    assert f["link_connected"] and f["navigating"], f
    assert f["loop_hz_flood"] > 0.9 * f["loop_hz_base"], f
    assert f["lat_p99_flood_ms"] < 50, f
    assert rig.daemon is not None and "Traceback" not in rig.daemon.text()
    assert f["reject_log_lines"] <= 0.05 * f["sent"], f  # rate-limited log
