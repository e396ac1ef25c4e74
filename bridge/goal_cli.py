"""`pioneer-goal X Y`: submit a goal to the daemon's queryable and follow it to the end.
`pioneer-goal --goal NAME`: the same for a goal of the daemon's map (``nav.map``) by its name.
`pioneer-goal --cancel`: end the goal that is running (a stop on ``<p>/cmd/stop``).

Ctrl-C while following cancels the goal this command sent, waits (up to 1 s) for the daemon to
confirm, and says so (exit 130). A Ctrl-C while the goal is being submitted is held until the
daemon's reply names the goal, then acted on: the daemon may already be driving it.

The progress bar is the length left along the planned path against its length when the path
first came (``nav.mode = "planned"``: ``Nav.path_remaining``); the path is replanned as the map
grows, so the bar can go back when a detour is found. With the paper's reactive navigator there
is no path, and the bar is the straight-line distance to the goal against the distance at the
start (it goes back on a detour). Each line says which one it shows.

Exit status: 0 reached (--cancel: cancelled, or no goal was running), 1 ended otherwise
(reached_uncertain: arrived by the estimate, but its uncertainty does not support the
tolerance; unreachable, cancelled, ...), 2 rejected, 3 no daemon answered, 4 the daemon went
away, 5 gave up waiting (--wait), 130 interrupted (Ctrl-C; the goal was cancelled).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import queue
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from typing import TextIO

import zenoh

from .client_auth import add_client_flags, client_setup
from .messages import GoalReply, GoalResult, Nav
from .version import add_version_flag

EXIT_REACHED, EXIT_ENDED, EXIT_REJECTED, EXIT_NO_DAEMON, EXIT_GONE, EXIT_WAIT = range(6)
EXIT_INTERRUPTED = 130
CANCEL_WAIT = 1.0  # s, how long Ctrl-C / --cancel wait for the daemon to confirm


def submit_goal(
    session: zenoh.Session,
    prefix: str,
    x: float,
    y: float,
    tolerance: float | None,
    timeout: float = 5.0,
    name: str | None = None,
) -> GoalReply | None:
    """Ask ``<prefix>/goal`` (by ``name``, a goal of the daemon's map, instead of x, y when
    given); None when no daemon answered within ``timeout``."""
    body: dict[str, float | str] = {"name": name} if name is not None else {"x": x, "y": y}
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
        self.start_distance: float | None = None  # straight-line, at the first sample
        self.start_path: float | None = None  # along the path, when the first one came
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
        if nav.path_remaining is not None:
            if self.start_path is None:
                self.start_path = max(nav.path_remaining, 1e-6)
            left, start, what = nav.path_remaining, self.start_path, "path"
        else:
            left, start, what = nav.distance, self.start_distance, "straight-line"
        frac = 1.0 - left / start
        line = (
            f"{bar(frac)} {100 * max(frac, 0):3.0f}%  {what} {left:5.2f} m"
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


@contextlib.contextmanager
def _sigint_deferred() -> Iterator[list[bool]]:
    """Ctrl-C inside the block is noted (the flag list gets True), not raised: the goal may be
    accepted and driving while its reply is still on the way, and only with the reply's id can
    it be cancelled. Outside the main thread (no signals there) the block just runs."""
    hit: list[bool] = []
    if threading.current_thread() is not threading.main_thread():
        yield hit
        return
    old = signal.signal(signal.SIGINT, lambda *_: hit.append(True))
    try:
        yield hit
    finally:
        signal.signal(signal.SIGINT, old)


def follow(
    session: zenoh.Session,
    prefix: str,
    x: float,
    y: float,
    tolerance: float | None,
    wait: float | None,
    out: TextIO,
    goal_name: str | None = None,
) -> int:
    navq: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    gone: queue.SimpleQueue[bool] = queue.SimpleQueue()
    sub = session.declare_subscriber(f"{prefix}/nav", lambda s: navq.put(s.payload.to_bytes()))
    live = session.liveliness().declare_subscriber(
        f"{prefix}/alive", lambda s: gone.put(True) if s.kind == zenoh.SampleKind.DELETE else None
    )
    try:
        with _sigint_deferred() as interrupted:
            reply = submit_goal(session, prefix, x, y, tolerance, name=goal_name)
        if reply is None:
            print(f"no daemon answered on {prefix}/goal", file=sys.stderr)
            return EXIT_INTERRUPTED if interrupted else EXIT_NO_DAEMON
        if not reply.accepted or reply.id is None:
            print(f"goal rejected: {reply.reason}", file=sys.stderr)
            return EXIT_INTERRUPTED if interrupted else EXIT_REJECTED
        try:
            if interrupted:  # Ctrl-C while the goal was being accepted
                raise KeyboardInterrupt
            rule = f"tolerance {reply.tolerance:g} m" if reply.tolerance is not None else ""
            if reply.x is not None and reply.y is not None:
                x, y = reply.x, reply.y  # a named goal: where the map has it
            named = f"{goal_name!r} " if goal_name else ""
            print(
                f"goal {reply.id} accepted: {named}({x:g}, {y:g}) {rule}".rstrip(),
                file=out,
                flush=True,
            )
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
                    res = f.result
                    why = f" ({res.detail})" if res is not None and res.detail else ""
                    print(f"\ngoal {reply.id}: {outcome}{why}", file=out, flush=True)
                    return EXIT_REACHED if outcome == "reached" else EXIT_ENDED
        except KeyboardInterrupt:
            return _interrupted(session, prefix, reply.id, navq, out)
        print("\ngave up waiting", file=sys.stderr)
        return EXIT_WAIT
    finally:
        live.undeclare()
        sub.undeclare()


def _await_end(navq: queue.SimpleQueue[bytes], goal_id: str, timeout: float) -> Nav | None:
    """The first nav sample that shows ``goal_id`` ended (None on timeout)."""
    end = time.monotonic() + timeout
    while (left := end - time.monotonic()) > 0:
        try:
            nav = Nav.model_validate_json(navq.get(timeout=left))
        except queue.Empty:
            return None
        if nav.last_result is not None and nav.last_result.id == goal_id:
            return nav
    return None


def _interrupted(
    session: zenoh.Session, prefix: str, goal_id: str, navq: queue.SimpleQueue[bytes], out: TextIO
) -> int:
    """Ctrl-C: cancel our goal (a stop), unless it already ended, and report the outcome."""
    session.put(f"{prefix}/cmd/stop", "{}")
    nav = _await_end(navq, goal_id, CANCEL_WAIT)
    res = nav.last_result if nav is not None else None
    if res is None:
        print(
            f"\ninterrupted: sent a stop for goal {goal_id}, no confirmation within "
            f"{CANCEL_WAIT:g} s",
            file=sys.stderr,
        )
    else:
        print(f"\ninterrupted: goal {goal_id} {res.outcome}", file=out, flush=True)
    return EXIT_INTERRUPTED


def cancel(session: zenoh.Session, prefix: str, out: TextIO, timeout: float = 3.0) -> int:
    """`--cancel`: stop the goal that is running, if any, and wait for the daemon to confirm."""
    navq: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    sub = session.declare_subscriber(f"{prefix}/nav", lambda s: navq.put(s.payload.to_bytes()))
    try:
        try:
            nav = Nav.model_validate_json(navq.get(timeout=timeout))
        except queue.Empty:
            print(f"no telemetry on {prefix}/nav within {timeout:g} s", file=sys.stderr)
            return EXIT_NO_DAEMON
        if nav.goal is None:
            print("no goal running", file=out)
            return EXIT_REACHED
        gid = nav.goal.id
        session.put(f"{prefix}/cmd/stop", "{}")
        done = _await_end(navq, gid, timeout)
        if done is None or done.last_result is None:
            print(
                f"sent a stop for goal {gid}; no confirmation within {timeout:g} s", file=sys.stderr
            )
            return EXIT_WAIT
        print(f"goal {gid} {done.last_result.outcome}", file=out)
        return EXIT_REACHED
    finally:
        sub.undeclare()


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="pioneer-goal",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("x", type=float, nargs="?", help="goal x (m, odometry frame)")
    ap.add_argument("y", type=float, nargs="?", help="goal y (m)")
    ap.add_argument("--goal", metavar="NAME", help="a goal of the daemon's map, by name")
    ap.add_argument("--cancel", action="store_true", help="cancel the goal that is running")
    ap.add_argument("--tolerance", type=float, help="goal radius (m); daemon default if absent")
    ap.add_argument("--wait", type=float, help="give up after this many seconds")
    add_client_flags(ap)
    add_version_flag(ap)
    args = ap.parse_args(argv)
    if args.goal is not None:
        if args.x is not None or args.cancel:
            ap.error("give X Y, or --goal NAME, or --cancel alone")
    elif args.cancel != (args.x is None):
        ap.error("give X Y, or --goal NAME, or --cancel alone")
    elif args.y is None and not args.cancel:
        ap.error("give both X and Y")
    prefix, conf = client_setup(ap, args)
    with zenoh.open(conf) as session:
        if args.cancel:
            return cancel(session, prefix, sys.stdout)
        if args.goal is not None:
            return follow(
                session, prefix, 0.0, 0.0, args.tolerance, args.wait, sys.stdout, args.goal
            )
        return follow(session, prefix, args.x, args.y, args.tolerance, args.wait, sys.stdout)


if __name__ == "__main__":
    sys.exit(main())
