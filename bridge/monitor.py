"""`pioneer-monitor`: live terminal view of odom, sonar, status and nav (plain ANSI redraw)."""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import zenoh
from pydantic import BaseModel

from .client_auth import add_client_flags, client_setup
from .messages import Nav, Odom, Sonar, Status

MODELS: dict[str, type[BaseModel]] = {"odom": Odom, "sonar": Sonar, "status": Status, "nav": Nav}
CLEAR = "\x1b[H\x1b[2J"


class Latest:
    """Newest raw sample per key (callbacks only store bytes; parsing happens on redraw)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._raw: dict[str, bytes] = {}
        self.counts: dict[str, int] = dict.fromkeys(MODELS, 0)

    def callback(self, key: str) -> Callable[[zenoh.Sample], None]:
        def cb(sample: zenoh.Sample) -> None:
            with self._lock:
                self._raw[key] = sample.payload.to_bytes()
                self.counts[key] += 1

        return cb

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            raw = dict(self._raw)
        return {k: MODELS[k].model_validate_json(v) for k, v in raw.items()}


def _bar(r: float, max_range: float, width: int = 24) -> str:
    n = round(min(r / max_range, 1.0) * width) if max_range > 0 else 0
    return "#" * n + "." * (width - n)


def render(prefix: str, snap: dict[str, Any], rates: dict[str, float]) -> str:
    lines = [f"pioneer-monitor  {prefix}   (Ctrl-C to quit)", ""]
    st: Status | None = snap.get("status")
    if st is None:
        lines.append("waiting for status ...")
    else:
        robot = f"{st.robot.name} ({st.robot.subclass})" if st.robot else "-"
        batt = f"{st.battery_v:.1f} V" if st.battery_v is not None else "-"
        lines += [
            f"link     {st.link:<12} {st.link_detail}",
            f"robot    {robot}   battery {batt}   motors {'on' if st.motors_enabled else 'off'}",
            f"mode     {st.mode:<12} e-stop {'ENGAGED' if st.estop else 'clear'}"
            f"   robot e-stop {'PRESSED' if st.robot_estop else 'no'}",
            f"stall    L {int(st.stall_left)} R {int(st.stall_right)}   bumpers "
            f"front {st.bumpers_front:#04x} rear {st.bumpers_rear:#04x}",
            f"loop     {st.loop.rate_hz:5.1f} / {st.loop.target_hz:g} Hz   overruns "
            f"{st.loop.overruns}   late SIPs {st.loop.late_sips}"
            f"   SIP age {st.loop.sip_age_ms:.1f} ms",
            f"errors   checksum {st.errors.bad_checksum}  length {st.errors.bad_length}  junk "
            f"{st.errors.junk_bytes}  link losses {st.errors.link_losses}  bad commands "
            f"{st.errors.bad_commands}",
        ]
    od: Odom | None = snap.get("odom")
    lines.append("")
    if od is not None:
        lines.append(
            f"odom     x {od.x:7.3f} m  y {od.y:7.3f} m  theta {math.degrees(od.theta):7.1f} deg"
            f"   v {od.v:6.3f} m/s  w {math.degrees(od.w):6.1f} deg/s"
        )
    nav: Nav | None = snap.get("nav")
    if nav is not None:
        if nav.goal is not None:
            lines.append(
                f"nav      goal {nav.goal.id} ({nav.goal.x:g}, {nav.goal.y:g})  distance "
                f"{nav.distance or 0:6.2f} m (radius {nav.goal.radius:.2f})"
                f"  t {nav.elapsed or 0:6.1f} s  u {nav.u:5.2f}"
                f"  w {nav.w:5.2f}  V {nav.system_energy or 0:8.3f}"
                f"{'  PHASE CHANGE' if nav.phase_change else ''}"
            )
            for c in nav.controllers:
                lines.append(
                    f"  {c.name:<5} {'active  ' if c.active else 'inactive'} u {c.u:5.2f}"
                    f" w {c.w:6.2f}  cov {min(c.covariance_u, 1e9):9.3g}  V {c.energy:8.3f}"
                )
        else:
            lines.append("nav      idle")
        if nav.last_result is not None:
            res = nav.last_result
            lines.append(f"last     goal {res.id}: {res.outcome} {res.detail}")
    so: Sonar | None = snap.get("sonar")
    if so is not None:
        lines.append("")
        for i, (r, p) in enumerate(zip(so.ranges, so.poses, strict=False)):
            lines.append(
                f"sonar {i:2d} {math.degrees(p.heading):5.0f} deg {r:5.2f} m |"
                f"{_bar(r, so.max_range)}|"
            )
    lines.append("")
    lines.append("rates    " + "  ".join(f"{k} {v:5.1f}/s" for k, v in rates.items()))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="pioneer-monitor", description=__doc__)
    ap.add_argument("--hz", type=float, default=5.0, help="redraw rate")
    ap.add_argument("--once", action="store_true", help="print one frame once all keys arrived")
    ap.add_argument("--wait", type=float, default=10.0, help="with --once: give up after (s)")
    add_client_flags(ap)
    args = ap.parse_args(argv)
    prefix, conf = client_setup(ap, args)
    latest = Latest()
    with zenoh.open(conf) as session:
        subs = [session.declare_subscriber(f"{prefix}/{k}", latest.callback(k)) for k in MODELS]
        try:
            return _loop(args, prefix, latest)
        except KeyboardInterrupt:
            return 0
        finally:
            for s in subs:
                s.undeclare()


def _loop(args: argparse.Namespace, prefix: str, latest: Latest) -> int:
    period = 1.0 / max(args.hz, 0.5)
    start = time.monotonic()
    prev_counts, prev_t = dict(latest.counts), start
    rates = dict.fromkeys(MODELS, 0.0)
    while True:
        time.sleep(period)
        now = time.monotonic()
        counts = dict(latest.counts)
        rates = {k: (counts[k] - prev_counts[k]) / (now - prev_t) for k in MODELS}
        prev_counts, prev_t = counts, now
        snap = latest.snapshot()
        if args.once:
            if all(k in snap for k in MODELS):
                print(render(prefix, snap, rates))
                return 0
            if now - start > args.wait:
                print(f"no telemetry on {prefix}/* within {args.wait:g} s", file=sys.stderr)
                return 1
            continue
        sys.stdout.write(CLEAR + render(prefix, snap, rates) + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    sys.exit(main())
