"""`pioneer-estop engage|clear`: latch or clear the daemon's e-stop and wait for it to show.

The command is a put on ``<p>/cmd/estop``; the e-stop is confirmed from ``<p>/status``
(``estop`` true or false). Exit status: 0 confirmed, 3 no status from the daemon, 5 not
confirmed within ``--wait`` (e.g. the command was refused by the access control).
"""

from __future__ import annotations

import argparse
import json
import queue
import sys
import time
from collections.abc import Sequence

import zenoh

from .client_auth import add_client_flags, client_setup
from .messages import Status
from .version import add_version_flag

EXIT_OK, EXIT_NO_DAEMON, EXIT_WAIT = 0, 3, 5


def set_estop(session: zenoh.Session, prefix: str, engage: bool, wait: float) -> int:
    q: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    sub = session.declare_subscriber(f"{prefix}/status", lambda s: q.put(s.payload.to_bytes()))
    action = "engage" if engage else "clear"
    try:
        try:
            q.get(timeout=wait)  # a daemon is there (and our subscriber is matched)
        except queue.Empty:
            print(f"no status on {prefix}/status within {wait:g} s", file=sys.stderr)
            return EXIT_NO_DAEMON
        session.put(f"{prefix}/cmd/estop", json.dumps({"action": action}))
        end = time.monotonic() + wait
        while (left := end - time.monotonic()) > 0:
            try:
                st = Status.model_validate_json(q.get(timeout=left))
            except queue.Empty:
                break
            if st.estop == engage:
                print(f"e-stop {'engaged' if engage else 'cleared'} (mode {st.mode})")
                return EXIT_OK
        print(f"e-stop {action}: not confirmed within {wait:g} s", file=sys.stderr)
        return EXIT_WAIT
    finally:
        sub.undeclare()


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="pioneer-estop",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("action", choices=["engage", "clear"])
    ap.add_argument("--wait", type=float, default=3.0, help="seconds to wait for confirmation")
    add_client_flags(ap)
    add_version_flag(ap)
    args = ap.parse_args(argv)
    prefix, conf = client_setup(ap, args)
    with zenoh.open(conf) as session:
        return set_estop(session, prefix, args.action == "engage", args.wait)


if __name__ == "__main__":
    sys.exit(main())
