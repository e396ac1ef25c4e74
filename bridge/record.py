"""`pioneer-record OUT.mcap`: record a robot's telemetry keys into an MCAP file.

Each sample is written twice: converted to the well-known Foxglove schemas (the same topics as
the live view, `bridge/fox.py`), and as the daemon's raw JSON on ``/raw/<key>`` with the
daemon's JSON Schema, so any tool (and `pioneer-bridge plot RUN.mcap`) can read the recording
without this package's converter. Stops on Ctrl-C / SIGTERM, after ``--duration`` seconds, or
with ``--until-idle`` when a goal ends (the running one, or the next one sent).
Needs the ``[viz]`` extra.

Exit status: 0 recorded, 3 no telemetry arrived within ``--wait``, 4 the daemon went away.
"""

from __future__ import annotations

import argparse
import json
import queue
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import zenoh

from .client_auth import add_client_flags, client_setup, stop_on_signals
from .runreport import Recording
from .version import add_version_flag

KEYS = ("odom", "sonar", "status", "nav", "map", "path")  # map, path: planned mode only
EXIT_OK, EXIT_NO_DATA, EXIT_GONE = 0, 3, 4
MCAP_HINT = "pip install 'pioneer-bridge[viz]' (foxglove-sdk) to record MCAP files"
TRUTH_TOPIC = "/truth/pose"  # the emulator's ground truth, when a demo writes the recording


class Tap:
    """Zenoh subscribers on ``<prefix>/{odom,sonar,status,nav,map,path}`` and the liveliness
    token.

    Callbacks only enqueue ``(key, raw, wall ns)``; the caller drains ``inbox``. ``alive`` is
    set while the daemon's ``<prefix>/alive`` token exists, ``gone`` once it went away."""

    def __init__(self, session: zenoh.Session, prefix: str) -> None:
        self.inbox: queue.SimpleQueue[tuple[str, bytes, int]] = queue.SimpleQueue()
        self.alive = threading.Event()
        self.gone = threading.Event()
        self._subs = [session.declare_subscriber(f"{prefix}/{k}", self._cb(k)) for k in KEYS]
        self._live = session.liveliness().declare_subscriber(
            f"{prefix}/alive", self._on_alive, history=True
        )

    def _cb(self, key: str) -> Callable[[zenoh.Sample], None]:
        def cb(sample: zenoh.Sample) -> None:
            self.inbox.put((key, sample.payload.to_bytes(), time.time_ns()))

        return cb

    def _on_alive(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            self.alive.clear()
            self.gone.set()
        else:
            self.gone.clear()
            self.alive.set()

    def close(self) -> None:
        self._live.undeclare()
        for s in self._subs:
            s.undeclare()


class McapRecorder:
    """A ``foxglove.Context`` with an MCAP sink and the converter (imports foxglove-sdk)."""

    def __init__(self, path: Path, overwrite: bool = True) -> None:
        import foxglove

        from .fox import FoxgloveOut

        self.path = path
        self.context = foxglove.Context()
        self.out = FoxgloveOut(self.context)
        self.truth = foxglove.Channel(
            TRUTH_TOPIC,
            schema={
                "title": "pioneer.truth_pose",
                "type": "object",
                "properties": {k: {"type": "number"} for k in ("t", "x", "y", "theta")},
            },
            context=self.context,
        )
        self.writer = foxglove.open_mcap(path, allow_overwrite=overwrite, context=self.context)

    def feed(self, key: str, raw: bytes, ns: int) -> None:
        self.out.feed(key, raw, ns)

    def add_truth(
        self, poses: Sequence[tuple[float, float, float, float]], t0_ns: int, scale: float = 1.0
    ) -> None:
        """Ground-truth path (t in simulated seconds since the emulator started at wall time
        t0_ns, running ``scale`` times faster than wall time)."""
        for t, x, y, th in poses:
            ns = t0_ns + int(t / scale * 1e9)
            self.truth.log({"t": t, "x": x, "y": y, "theta": th}, log_time=ns)

    def close(self) -> None:
        self.writer.close()


def read_mcap(path: str | Path) -> tuple[Recording, dict[str, int]]:
    """The run back from a recording's raw JSON channels (needs the ``mcap`` package).
    Returns the recording and the message count per topic."""
    from mcap.reader import make_reader

    rec = Recording()
    counts: dict[str, int] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for _schema, channel, message in reader.iter_messages(log_time_order=True):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic.startswith("/raw/"):
                rec.add(channel.topic[len("/raw/") :], message.data)
            elif channel.topic == TRUTH_TOPIC:
                d = json.loads(message.data)
                rec.truth.append((d["t"], d["x"], d["y"], d["theta"]))
    return rec, counts


def _goal_ended(raw: bytes, state: dict[str, Any]) -> bool:
    """--until-idle: True once a goal ended during the recording (a result newer than the one
    in the first nav sample)."""
    from .messages import Nav

    n = Nav.model_validate_json(raw)
    rid = n.last_result.id if n.last_result is not None else None
    if "first" not in state:
        state["first"] = rid
        return False
    return rid is not None and rid != state["first"]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="pioneer-record",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("out", metavar="OUT.mcap", help="MCAP file to write (overwritten)")
    ap.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    ap.add_argument("--until-idle", action="store_true", help="stop when the running goal ends")
    ap.add_argument("--wait", type=float, default=10.0, help="give up if no telemetry (s)")
    add_client_flags(ap)
    add_version_flag(ap)
    args = ap.parse_args(argv)
    prefix, conf = client_setup(ap, args)
    stop = stop_on_signals()
    rec = McapRecorder(Path(args.out))
    rc, state = EXIT_OK, dict[str, Any]()
    start = time.monotonic()
    with zenoh.open(conf) as session:
        tap = Tap(session, prefix)
        print(f"recording {prefix}/{{{','.join(KEYS)}}} to {args.out}", flush=True)
        try:
            while not stop.is_set():
                if args.duration is not None and time.monotonic() - start >= args.duration:
                    break
                if tap.gone.is_set():
                    print("daemon went away", file=sys.stderr)
                    rc = EXIT_GONE
                    break
                if sum(rec.out.counts.values()) == 0 and time.monotonic() - start > args.wait:
                    print(f"no telemetry on {prefix}/* within {args.wait:g} s", file=sys.stderr)
                    rc = EXIT_NO_DATA
                    break
                try:
                    key, raw, ns = tap.inbox.get(timeout=0.1)
                except queue.Empty:
                    continue
                rec.feed(key, raw, ns)
                if args.until_idle and key == "nav" and _goal_ended(raw, state):
                    break
            while True:  # what already arrived is still written
                try:
                    rec.feed(*tap.inbox.get_nowait())
                except queue.Empty:
                    break
        finally:
            tap.close()
            rec.close()
    counts = ", ".join(f"{k} {n}" for k, n in rec.out.counts.items())
    print(f"wrote {args.out}: {counts}", flush=True)
    return rc


if __name__ == "__main__":
    sys.exit(main())
