"""Protocol throughput benchmark: `python -m bench.bench_protocol [--repeat N] [--quick]`.

Decodes a SIP-heavy stream (MobileSim-style SIPs with 16 sonar readings, 89 bytes each, plus an
occasional ENCODERpac) fed in 1-byte, 64-byte and 4 KiB chunks, and times encoders. Prints
min / median / max over repeated runs, and the machine it ran on. Last, one SIP through a
connected ``RobotSession.receive`` (the daemon's decode), back to back and at the daemon's pace
(one per 100 ms, sleeping between): what the caches cost at 10 Hz (bench/README.md, Findings).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable

from protocol import (
    EncoderPacket,
    Sip,
    SipInterpreter,
    SonarReading,
    StreamDecoder,
    commands_si,
    params_for,
)
from protocol.framing import Packet
from protocol.packets import SyncReply
from protocol.session import RobotSession
from protocol.sip import SIP_IDS


def make_stream(n_packets: int) -> bytes:
    out = []
    for i in range(n_packets):
        if i % 10 == 9:
            out.append(EncoderPacket(i * 7, -i * 7).to_bytes())
            continue
        out.append(
            Sip(
                x=(i * 20) & 0xFFFF, y=i & 0xFF, th=(i % 4096) - 2048, left_vel=200,
                right_vel=180, battery=130, flags=0x1F,
                sonar=tuple(SonarReading(k, 500 + 37 * k + i % 100) for k in range(16)),
                grip_state=0, anport=0, analog=0, digin=0xFF, digout=0xFF, battery_x10=130,
                charge_state=0, rot_vel=-11, fault_flags=0, lat_vel=0, temperature=-127,
                state_of_charge=0,
            ).to_bytes()
        )  # fmt: skip
    return b"".join(out)


def run(fn: Callable[[], int], repeat: int) -> list[float]:
    """Seconds per run of fn (which returns the number of items it processed)."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return times


def decode_job(stream: bytes, chunk: int, full: bool) -> Callable[[], int]:
    chunks = [stream[i : i + chunk] for i in range(0, len(stream), chunk)]
    interp = SipInterpreter(params_for("p3dx-sh"))

    def job() -> int:
        d = StreamDecoder()
        n = 0
        for c in chunks:
            for p in d.feed(c):
                n += 1
                if full and p.id in SIP_IDS:
                    interp.update(Sip.decode(p))
        return n

    return job


def paced_receive(sip: bytes, pause: float, n: int) -> list[float]:
    """Microseconds of ``RobotSession.receive`` for one SIP, ``n`` times, ``pause`` s apart."""
    session = RobotSession()
    session.open(0.0)
    ident = SyncReply("MobileSim", "Pioneer", "p3dx-sh")
    for reply in (Packet(0).to_bytes(), Packet(1).to_bytes(), ident.to_bytes()):  # SYNC0/1/2
        session.receive(reply, 0.0)
    assert session.connected
    out = []
    for i in range(n):
        if pause:
            time.sleep(pause)
        now = 1.0 + 0.1 * i
        t0 = time.perf_counter()
        session.receive(sip, now)
        out.append(1e6 * (time.perf_counter() - t0))
        session.tick(now)
    return out[n // 10 :]  # the first calls warm up


def report(label: str, times: list[float], items: int, nbytes: int | None) -> None:
    rates = sorted(items / t for t in times)
    lo, med, hi = rates[0], statistics.median(rates), rates[-1]
    line = f"{label:<44} {lo / 1e3:9.1f} {med / 1e3:9.1f} {hi / 1e3:9.1f} kpkt/s"
    if nbytes is not None:
        mb = [nbytes / t / 1e6 for t in times]
        line += f"   {min(mb):6.2f} {statistics.median(mb):6.2f} {max(mb):6.2f} MB/s"
    print(line)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--packets", type=int, default=20000)
    ap.add_argument("--quick", action="store_true", help="small sizes (smoke test)")
    a = ap.parse_args(argv)
    if a.quick:
        a.repeat, a.packets = 3, 2000
    print(f"python {platform.python_version()} ({platform.python_implementation()})")
    print(f"machine: {platform.platform()}, {platform.machine()}, {os.cpu_count()} CPUs")
    print(f"processor: {platform.processor() or 'n/a'}; repeat={a.repeat}")
    stream = make_stream(a.packets)
    n = a.packets
    print(f"stream: {n} packets, {len(stream)} bytes (90% SIPs of 89 bytes, 10% ENCODERpac)")
    print(f"{'':<44} {'min':>9} {'median':>9} {'max':>9}")
    for chunk in (1, 64, 4096):
        s = stream if chunk > 1 else stream[: len(stream) // 4]
        job = decode_job(s, chunk, False)
        report(f"StreamDecoder.feed, {chunk}-byte chunks", run(job, a.repeat), job(), len(s))
    for chunk in (64, 4096):
        job = decode_job(stream, chunk, True)
        report(f"feed + Sip.decode + SipInterpreter, {chunk} B", run(job, a.repeat), n, len(stream))
    sip = Sip.decode(StreamDecoder().feed(stream[:89])[0])
    items = n

    def enc_sip() -> int:
        for _ in range(items):
            sip.to_bytes()
        return items

    def enc_cmd() -> int:
        for i in range(items):
            commands_si.vel((i % 1000) / 1000.0)
        return items

    report("Sip.to_bytes (16 sonar, MobileSim tail)", run(enc_sip, a.repeat), items, None)
    report("commands_si.vel", run(enc_cmd, a.repeat), items, None)
    paced = 30 if a.quick else 150
    for pause, what in ((0.0, "back to back"), (0.1, "one per 100 ms")):
        us = sorted(paced_receive(stream[:89], pause, paced))
        mid = statistics.median(us)
        label = f"RobotSession.receive, one SIP, {what}"
        print(f"{label:<44} {us[0]:9.1f} {mid:9.1f} {us[-1]:9.1f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
