"""Oversize payloads: rejected on their length before any copy/decode, and the daemon's memory
stays flat (soak once saw +24 MB RSS after the first five 1 MB messages)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import zenoh

from sim_firmware.launch import free_port

from .procs import start_daemon, start_sim, watcher

MB = 1 << 20


def _rss_mb(pid: int) -> float:
    text = Path(f"/proc/{pid}/status").read_text()
    m = re.search(r"VmRSS:\s+(\d+) kB", text)
    assert m is not None
    return int(m[1]) / 1024


def test_one_megabyte_payloads_rejected_and_rss_flat(tmp_path: Path) -> None:
    sim, url = start_sim(tmp_path, mode="pty", scale=5.0)
    ep = f"tcp/127.0.0.1:{free_port()}"
    d = start_daemon(tmp_path, port=url, endpoint=ep, scale=5.0)
    try:
        with watcher(ep, "pioneer/t1") as w:
            w.wait_for(lambda w: w.status.link == "connected" and "odom" in w.latest, 20, "up")
            w.wait_for(lambda w: w.status.loop.cycles > 50, 20, "warm")
            r0 = _rss_mb(d.popen.pid)
            big = json.dumps({"x": 1.0, "y": 0.0, "pad": "a" * MB})
            reasons = set()
            for _ in range(30):
                for r in w.session.get("pioneer/t1/goal", payload=big, timeout=5.0):
                    assert r.ok is not None
                    reasons.add(json.loads(r.ok.payload.to_bytes())["reason"])
                for key in ("cmd/goal", "cmd/vel", "cmd/estop"):
                    # BLOCK: the default DROP may shed a 1 MB put when the queue is full (CI
                    # counted 119 of 120 once); this test counts the daemon's rejections
                    w.session.put(
                        f"pioneer/t1/{key}", big, congestion_control=zenoh.CongestionControl.BLOCK
                    )
            w.wait_for(lambda w: w.status.errors.bad_commands >= 120, 10, "all 120 counted")
            r1 = _rss_mb(d.popen.pid)
            print(f"\nRSS {r0:.1f} -> {r1:.1f} MB (+{r1 - r0:.1f}) after 120 x 1 MB; {reasons}")
            limit = "limit 65536, zenoh.max_payload"
            assert reasons == {f"invalid goal: payload too large ({len(big)} bytes; {limit})"}
            assert r1 - r0 < 10.0
            assert w.goal(0.5, 0.0).accepted  # still serving normal commands
            w.wait_for(lambda w: w.status.mode == "navigating", 5, "navigating")
            assert not w.status.estop  # the 1 MB estop put was rejected
        assert "Traceback" not in d.text()
    finally:
        d.stop()
        sim.stop()
