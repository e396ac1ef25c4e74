"""`pioneer-goal X Y`: submit a goal to the daemon's queryable and follow it to the end.

Exit status: 0 reached, 1 ended otherwise (reached_uncertain: arrived by the estimate, but its
uncertainty does not support the tolerance; unreachable, cancelled, ...), 2 rejected,
3 no daemon answered, 4 the daemon went away, 5 gave up waiting (--wait).
"""

from __future__ import annotations

import argparse
import json
import queue
import sys
import time
from collections.abc import Sequence
from typing import TextIO

import zenoh

from .client_auth import add_client_flags, client_setup
from .messages import GoalReply, GoalResult, Nav

EXIT_REACHED, EXIT_ENDED, EXIT_REJECTED, EXIT_NO_DAEMON, EXIT_GONE, EXIT_WAIT = range(6)


def submit_goal(
    session: zenoh.Session,
    prefix: str,
    x: float,
    y: float,
    tolerance: float | None,
    timeout: float = 5.0,
) -> GoalReply | None:
    """Ask ``<prefix>/goal``; None when no daemon answered within ``timeout``."""
    body: dict[str, float] = {"x": x, "y": y}
    if tolerance is not None:
        body["tolerance"] = tolerance
    for r in session.get(f"{prefix}/goal", payload=json.dumps(body), timeout=timeout):
        if r.ok is not None:
            return GoalReply.model_validate_json(r.ok.payload.to_bytes())
        if r.err is not None:
            return GoalReply(accepted=False, reason=r.err.payload.to_string())
    return None


def bar(fraction: float, width: int = 30) -> str:
    n = round(max(0.0, min(1.0, fraction)) * width)
    return "[" + "#" * n + "." * (width - n) + "]"


class Follower:
    """Consumes nav samples for one goal id; returns the outcome when the goal ends."""

    def __init__(self, goal_id: str, out: TextIO) -> None:
        self.goal_id = goal_id
        self.out = out
        self.start_distance: float | None = None
        self.result: GoalResult | None = None  # how the goal ended
        self._last_line = 0.0
        self._tty = out.isatty()

    def feed(self, nav: Nav) -> str | None:
        res = nav.last_result
        if res is not None and res.id == self.goal_id:
            self.result = res
            return res.outcome
        if nav.goal is None or nav.goal.id != self.goal_id or nav.distance is None:
            return None
        if self.start_distance is None:
            self.start_distance = max(nav.distance, 1e-6)
        frac = 1.0 - nav.distance / self.start_distance
        line = (
            f"{bar(frac)} {100 * max(frac, 0):3.0f}%  distance {nav.distance:5.2f} m"
            f"  t {nav.elapsed or 0:6.1f} s  v {nav.u:4.2f} m/s"
        )
        now = time.monotonic()
        if self._tty:
            self.out.write("\r" + line)
            self.out.flush()
        elif now - self._last_line >= 1.0:
            self._last_line = now
            print(line, file=self.out, flush=True)
        return None


def follow(
    session: zenoh.Session,
    prefix: str,
    x: float,
    y: float,
    tolerance: float | None,
    wait: float | None,
    out: TextIO,
) -> int:
    navq: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    gone: queue.SimpleQueue[bool] = queue.SimpleQueue()
    sub = session.declare_subscriber(f"{prefix}/nav", lambda s: navq.put(s.payload.to_bytes()))
    live = session.liveliness().declare_subscriber(
        f"{prefix}/alive", lambda s: gone.put(True) if s.kind == zenoh.SampleKind.DELETE else None
    )
    try:
        reply = submit_goal(session, prefix, x, y, tolerance)
        if reply is None:
            print(f"no daemon answered on {prefix}/goal", file=sys.stderr)
            return EXIT_NO_DAEMON
        if not reply.accepted or reply.id is None:
            print(f"goal rejected: {reply.reason}", file=sys.stderr)
            return EXIT_REJECTED
        rule = f"tolerance {reply.tolerance:g} m" if reply.tolerance is not None else ""
        print(f"goal {reply.id} accepted: ({x:g}, {y:g}) {rule}".rstrip(), file=out, flush=True)
        f = Follower(reply.id, out)
        deadline = None if wait is None else time.monotonic() + wait
        while deadline is None or time.monotonic() < deadline:
            if not gone.empty():
                print("\ndaemon went away", file=sys.stderr)
                return EXIT_GONE
            try:
                raw = navq.get(timeout=0.2)
            except queue.Empty:
                continue
            outcome = f.feed(Nav.model_validate_json(raw))
            if outcome is not None:
                why = f" ({f.result.detail})" if f.result is not None and f.result.detail else ""
                print(f"\ngoal {reply.id}: {outcome}{why}", file=out, flush=True)
                return EXIT_REACHED if outcome == "reached" else EXIT_ENDED
        print("\ngave up waiting", file=sys.stderr)
        return EXIT_WAIT
    finally:
        live.undeclare()
        sub.undeclare()


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="pioneer-goal",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("x", type=float, help="goal x (m, odometry frame)")
    ap.add_argument("y", type=float, help="goal y (m)")
    ap.add_argument("--tolerance", type=float, help="goal radius (m); daemon default if absent")
    ap.add_argument("--wait", type=float, help="give up after this many seconds")
    add_client_flags(ap)
    args = ap.parse_args(argv)
    prefix, conf = client_setup(ap, args)
    with zenoh.open(conf) as session:
        return follow(session, prefix, args.x, args.y, args.tolerance, args.wait, sys.stdout)


if __name__ == "__main__":
    sys.exit(main())
