"""`pioneer-monitor`: live terminal view of odom, sonar, status and nav (plain ANSI redraw).

Fits an 80x24 terminal. The second line gives each key's age and rate; a key older than
``--stale`` seconds (1) is shown blank, and so is everything once the daemon's liveliness token
``<p>/alive`` goes away ("DAEMON GONE"); while the robot link is down, odometry, battery, SIP age
and sonar are blank too instead of frozen.
"""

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
from .version import add_version_flag

MODELS: dict[str, type[BaseModel]] = {"odom": Odom, "sonar": Sonar, "status": Status, "nav": Nav}
CLEAR = "\x1b[H\x1b[2J"


STALE = 1.0  # s without a sample before a key's values are blanked
WIDTH, HEIGHT = 80, 24


class Latest:
    """Newest raw sample per key and when it came (callbacks only store bytes; parsing happens
    on redraw), and the daemon's liveliness token."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._raw: dict[str, bytes] = {}
        self._when: dict[str, float] = {}
        self.counts: dict[str, int] = dict.fromkeys(MODELS, 0)
        self.alive: bool | None = None  # None: token never seen; False: it went away

    def callback(self, key: str) -> Callable[[zenoh.Sample], None]:
        def cb(sample: zenoh.Sample) -> None:
            with self._lock:
                self._raw[key] = sample.payload.to_bytes()
                self._when[key] = time.monotonic()
                self.counts[key] += 1

        return cb

    def on_alive(self, sample: zenoh.Sample) -> None:
        self.alive = sample.kind != zenoh.SampleKind.DELETE

    def snapshot(self) -> tuple[dict[str, Any], dict[str, float]]:
        """Parsed newest message per key, and each key's age (s)."""
        now = time.monotonic()
        with self._lock:
            raw, when = dict(self._raw), dict(self._when)
        msgs = {k: MODELS[k].model_validate_json(v) for k, v in raw.items()}
        return msgs, {k: now - t for k, t in when.items()}


def _bar(r: float, max_range: float, width: int = 4) -> str:
    n = round(min(r / max_range, 1.0) * width) if max_range > 0 else 0
    return "#" * n + "." * (width - n)


def _age(a: float | None) -> str:
    if a is None:
        return "never"
    return f"{a:.1f}s" if a < 100 else f"{a:.0f}s"


def render(
    prefix: str,
    snap: dict[str, Any],
    ages: dict[str, float],
    rates: dict[str, float],
    *,
    alive: bool | None = True,
    once: bool = False,
    stale: float = STALE,
) -> str:
    """One frame, at most 80 columns x 23 lines. A key older than ``stale`` s, every key once
    the daemon is gone, and odometry, SIP age and sonar while the robot link is down, are shown
    blank ("-") rather than frozen."""
    daemon = {True: "daemon present", False: "DAEMON GONE", None: "daemon not seen"}[alive]
    head = f"pioneer-monitor  {prefix}  {daemon}"
    lines = [head if once else f"{head}   (Ctrl-C to quit)"]
    lines.append(
        "age      "
        + "  ".join(
            f"{k} {_age(ages.get(k))}{'!' if ages.get(k, math.inf) > stale else ''}"
            f" {rates.get(k, 0.0):4.1f}/s"
            for k in MODELS
        )
    )

    def fresh(key: str) -> Any:
        return snap.get(key) if alive is not False and ages.get(key, math.inf) <= stale else None

    st: Status | None = fresh("status")
    link_up = st is not None and st.link == "connected"
    if st is None:
        why = "daemon gone" if alive is False else ("stale" if "status" in snap else "waiting")
        lines += [
            f"link     - ({why})",
            "robot    -",
            "mode     -",
            "stall    -",
            "loop     -",
            "errors   -",
        ]
    else:
        robot = f"{st.robot.name} ({st.robot.subclass})" if st.robot else "-"
        batt = f"{st.battery_v:.1f} V" if st.battery_v is not None and link_up else "-"
        sip = f"{st.loop.sip_age_ms:.1f} ms" if link_up else "-"
        lines += [
            f"link     {st.link:<12} {st.link_detail}"[:WIDTH],
            f"robot    {robot}   battery {batt}   motors {'on' if st.motors_enabled else 'off'}",
            f"mode     {st.mode:<10} e-stop {'ENGAGED' if st.estop else 'clear'}"
            f"   robot e-stop {'PRESSED' if st.robot_estop else 'no'}  {st.mode_detail}"[:WIDTH],
            f"stall    L {int(st.stall_left)} R {int(st.stall_right)}   bumpers "
            f"front {st.bumpers_front:#04x} rear {st.bumpers_rear:#04x}",
            f"loop     {st.loop.rate_hz:5.1f} / {st.loop.target_hz:g} Hz   overruns "
            f"{st.loop.overruns}   late SIPs {st.loop.late_sips}   SIP age {sip}",
            f"errors   checksum {st.errors.bad_checksum}  length {st.errors.bad_length}  junk "
            f"{st.errors.junk_bytes}  link losses {st.errors.link_losses}  bad cmds "
            f"{st.errors.bad_commands}"[:WIDTH],
        ]
        if st.state_error:  # the e-stop state file (bridge/estop_state.py)
            lines.append(f"STATE    {st.state_error}"[:WIDTH])
    od: Odom | None = fresh("odom")
    if od is not None and link_up:
        lines.append(
            f"odom     x {od.x:7.3f} m  y {od.y:7.3f} m  theta {math.degrees(od.theta):6.1f} deg"
            f"  v {od.v:5.2f} m/s  w {math.degrees(od.w):5.1f} d/s"[:WIDTH]
        )
    else:
        lines.append("odom     -")
    nav: Nav | None = fresh("nav")
    ctrl: list[str] = []
    if nav is None:
        lines.append("nav      -")
    elif nav.goal is not None:
        lines.append(
            f"nav      {nav.state} {nav.goal.id} ({nav.goal.x:g}, {nav.goal.y:g})  "
            f"{nav.distance or 0:5.2f} m (r {nav.goal.radius:.2f})  t {nav.elapsed or 0:5.1f} s"
            f"  V {nav.system_energy or 0:7.3f}{'  PHASE' if nav.phase_change else ''}"[:WIDTH]
        )
        for c in nav.controllers:
            ctrl.append(
                f"  {c.name:<5} {'active  ' if c.active else 'inactive'} u {c.u:5.2f}"
                f" w {c.w:6.2f}  cov {min(c.covariance_u, 1e9):9.3g}  V {c.energy:8.3f}"
            )
    else:
        lines.append("nav      idle")
    lines += ctrl[:5] + [""] * (5 - min(len(ctrl), 5))
    res = nav.last_result if nav is not None else None
    lines.append(
        f"last     goal {res.id}: {res.outcome} {res.detail}"[:WIDTH] if res else "last     -"
    )
    so: Sonar | None = fresh("sonar")
    if so is not None and link_up:
        cells = [
            f"{i:2d} {math.degrees(p.heading):4.0f} {r:4.2f} {_bar(r, so.max_range)}"
            for i, (r, p) in enumerate(zip(so.ranges, so.poses, strict=False))
        ]
        for row in range(0, len(cells), 4):
            lines.append("sonar " + " ".join(f"{c:<17}" for c in cells[row : row + 4]).rstrip())
    else:
        lines += ["sonar    - (no, deg, m)"] + [""] * 3
    return "\n".join(ln[:WIDTH] for ln in lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="pioneer-monitor", description=__doc__)
    ap.add_argument("--hz", type=float, default=5.0, help="redraw rate")
    ap.add_argument("--once", action="store_true", help="print one frame once all keys arrived")
    ap.add_argument("--wait", type=float, default=10.0, help="with --once: give up after (s)")
    ap.add_argument("--stale", type=float, default=STALE, help="blank a key older than (s)")
    add_client_flags(ap)
    add_version_flag(ap)
    args = ap.parse_args(argv)
    prefix, conf = client_setup(ap, args)
    latest = Latest()
    with zenoh.open(conf) as session:
        subs = [session.declare_subscriber(f"{prefix}/{k}", latest.callback(k)) for k in MODELS]
        live = session.liveliness().declare_subscriber(
            f"{prefix}/alive", latest.on_alive, history=True
        )
        try:
            return _loop(args, prefix, latest)
        except KeyboardInterrupt:
            return 0
        finally:
            live.undeclare()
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
        snap, ages = latest.snapshot()
        frame = render(
            prefix, snap, ages, rates, alive=latest.alive, once=args.once, stale=args.stale
        )
        if args.once:
            if all(k in snap for k in MODELS):
                print(frame)
                return 0
            if now - start > args.wait:
                print(f"no telemetry on {prefix}/* within {args.wait:g} s", file=sys.stderr)
                return 1
            continue
        sys.stdout.write(CLEAR + frame + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    sys.exit(main())
