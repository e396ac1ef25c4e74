"""Latency floor: the least a host can do per SIP, over the same pyserial pty as the daemon.

    python -m bench.echo_floor PORT [--seconds S]

Handshakes with `protocol.ClientConnection` (as the daemon does), then for every SIP packet
writes one PULSE at once: no decoding beyond framing, no control, no Zenoh. Prints ``ECHO ready``
once connected. Exits on SIGTERM or after --seconds.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time

import serial

from protocol.client import ClientConnection, ClientState
from protocol.commands_si import pulse
from protocol.events import Connected
from protocol.sip import SIP_IDS


def run(port_url: str, seconds: float) -> int:
    port = serial.serial_for_url(port_url, baudrate=9600, timeout=0.02, exclusive=True)
    client = ClientConnection(enable_motors=False, sonar=True)
    client.start(time.monotonic())
    port.write(client.data_to_send())
    deadline = time.monotonic() + 20.0
    while client.state is not ClientState.CONNECTED:
        if time.monotonic() > deadline or client.state is ClientState.FAILED:
            print(f"ECHO failed: {client.failure}", file=sys.stderr)
            return 1
        data = port.read(max(1, port.in_waiting))
        now = time.monotonic()
        events = client.receive_data(data, now) if data else client.tick(now)
        port.write(client.data_to_send())
        if any(isinstance(e, Connected) for e in events):
            break
    print("ECHO ready", flush=True)
    stop = False

    def _term(*_: object) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGTERM, _term)
    cmd = pulse()
    dec = client.decoder  # same framing decoder, used directly: nothing else per SIP
    end = time.monotonic() + seconds
    while not stop and time.monotonic() < end:
        data = port.read(max(1, port.in_waiting))
        if not data:
            continue
        for p in dec.feed(data):
            if p.id in SIP_IDS:
                port.write(cmd)
    port.write(client.data_to_send())
    client.close()
    port.write(client.data_to_send())
    port.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("port")
    p.add_argument("--seconds", type=float, default=3600.0)
    a = p.parse_args(argv)
    return run(a.port, a.seconds)


if __name__ == "__main__":
    sys.exit(main())
