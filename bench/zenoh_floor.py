"""Zenoh floor: one publisher process stamping CLOCK_MONOTONIC into each message at 10 Hz.

    python -m bench.zenoh_floor --listen tcp/127.0.0.1:PORT [--rate HZ] [--seconds S]

Prints ``ZFLOOR ready`` once its session is open, then publishes JSON ``{"t_mono": ...}`` on
``bench/zfloor`` (a payload the size of the daemon's odom message) until SIGTERM or --seconds;
at exit prints ``ZFLOOR put_us <json list of put() durations in us>``.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time

import zenoh

from bridge.zconf import session_config

KEY = "bench/zfloor"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--listen", required=True)
    p.add_argument("--rate", type=float, default=10.0)
    p.add_argument("--seconds", type=float, default=3600.0)
    a = p.parse_args(argv)
    stop = False

    def _term(*_: object) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGTERM, _term)
    put_us: list[float] = []
    with zenoh.open(session_config(listen=[a.listen])) as s:
        pub = s.declare_publisher(
            KEY,
            encoding=zenoh.Encoding.APPLICATION_JSON,
            congestion_control=zenoh.CongestionControl.DROP,
        )
        print("ZFLOOR ready", flush=True)
        period = 1.0 / a.rate
        nxt = time.monotonic()
        end = nxt + a.seconds
        pad = "x" * 60  # ~ the size of an odom message
        while not stop and time.monotonic() < end:
            nxt += period
            time.sleep(max(0.0, nxt - time.monotonic()))
            t = time.monotonic()
            pub.put(json.dumps({"t_mono": t, "pad": pad}))
            put_us.append((time.monotonic() - t) * 1e6)
        pub.undeclare()
    print("ZFLOOR put_us " + json.dumps([round(x, 1) for x in put_us]), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
