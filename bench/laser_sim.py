"""Emulator with the simulated laser on over TCP: its CPU, and whether SIPs still hold 10 Hz.

Starts `python -m sim_firmware --world office --tcp 127.0.0.1:0` twice (MobileSim identity,
real time): once with the laser enabled by the client exactly as ARIA does it (start -90, end
+90, increment 1 deg, enable extended: 181 readings, 6 packets of 0x61 after every SIP), once
with `--no-laser`. A raw TCP client does the handshake, enables the motors and drives slowly in
a circle (so every scan is ray cast from a new pose), sends a PULSE every 0.5 s and stamps every
packet on arrival. Prints SIP inter-arrival min / median / p99 / max, laser scans per second,
the robot->host byte rate, and the emulator's CPU (utime + stime from /proc over the window).
"""

from __future__ import annotations

import itertools
import select
import socket
import time

from protocol import Command, StreamDecoder, encode_command
from protocol.laser import LASER_EXT_ID, LaserPacket, LaserScanAssembler

from .figures import Figure, Stats, emit
from .machine import CpuWindow, base_parser, nice_note, print_header
from .procs import PY, Fleet

HANDSHAKE = [
    bytes.fromhex("fa fb 03 00 00 00"),
    bytes.fromhex("fa fb 03 01 00 01"),
    bytes.fromhex("fa fb 03 02 00 02"),
    bytes.fromhex("fa fb 06 01 3b 01 00 02 3b"),
]
LASER_ON = [  # ARIA's ArSimulatedLaser: 36, 37, 38, then 35 with 2 (SRISim laser compat)
    bytes.fromhex("fa fb 06 24 1b 5a 00 7e 1b"),
    bytes.fromhex("fa fb 06 25 3b 5a 00 7f 3b"),
    bytes.fromhex("fa fb 06 26 3b 64 00 8a 3b"),
    bytes.fromhex("fa fb 06 23 3b 02 00 25 3b"),
]


def run(fleet: Fleet, laser: bool, duration: float) -> dict[str, object]:
    argv = [PY, "-m", "sim_firmware", "--world", "office", "--tcp", "127.0.0.1:0"]
    argv += ["--log-level", "WARNING", "--laser" if laser else "--no-laser"]
    proc = fleet.spawn(f"sim-laser-{'on' if laser else 'off'}", argv)
    line = proc.ready(30.0, prefix="TCP ")
    if line is None:
        raise RuntimeError(f"emulator not ready:\n{proc.tail()}")
    host, port = line.split()[1].rsplit(":", 1)
    sock = socket.create_connection((host, int(port)), timeout=5)
    sock.setblocking(False)
    for b in HANDSHAKE:
        sock.sendall(b)
    dec = StreamDecoder()
    asm = LaserScanAssembler()
    sips: list[float] = []
    scans = 0
    nbytes = 0
    for b in [
        encode_command(Command.ENABLE, 1),
        encode_command(Command.VEL, 150),
        encode_command(Command.RVEL, 10),
        *(LASER_ON if laser else []),
    ]:
        sock.sendall(b)
    settle = time.monotonic() + 1.0  # first SIPs, laser enabled; read but not counted
    while time.monotonic() < settle:
        if select.select([sock], [], [], 0.05)[0]:
            dec.feed(sock.recv(65536))
    asm.reset()
    cpu = CpuWindow({"sim": proc.pid})
    cpu.start()
    t_end = time.monotonic() + duration
    next_pulse = 0.0
    while (now := time.monotonic()) < t_end:
        if now >= next_pulse:
            sock.sendall(encode_command(Command.PULSE))
            next_pulse = now + 0.5
        r, _, _ = select.select([sock], [], [], 0.1)
        if not r:
            continue
        data = sock.recv(65536)
        t = time.monotonic()
        nbytes += len(data)
        for pk in dec.feed(data):
            if pk.id == 0x32:
                sips.append(t)
            elif pk.id == LASER_EXT_ID and asm.feed(LaserPacket.decode(pk)) is not None:
                scans += 1
    use = cpu.stop()["sim"]
    span = sips[-1] - sips[0] if len(sips) > 1 else float("nan")
    sock.close()
    proc.stop()
    gaps = [1000.0 * (b - a) for a, b in itertools.pairwise(sips)]
    return {
        "cpu": use,
        "gaps": Stats.of(gaps),
        "sip_hz": (len(sips) - 1) / span,
        "scan_hz": scans / duration,
        "bytes_s": nbytes / duration,
    }


def main() -> None:
    p = base_parser(__doc__)
    p.add_argument("--duration", type=float, default=30.0, help="seconds per run (default 30)")
    args = p.parse_args()
    duration = 5.0 if args.quick else args.duration
    print_header(f"Simulated laser over TCP, {duration:g} s per run{nice_note(args.nice)}")
    with Fleet(nice=args.nice) as fleet:
        for laser in (True, False):
            tag = "on" if laser else "off"
            r = run(fleet, laser, duration)
            gaps = r["gaps"]
            assert isinstance(gaps, Stats)
            emit(
                Figure(
                    f"laser.{tag}.sip_period",
                    f"SIP period, laser {tag}",
                    "ms",
                    gaps,
                    target="median 100 ms, max <= 150 ms" if laser else "",
                    met=(abs(gaps.median - 100.0) <= 2.0 and gaps.max <= 150.0) if laser else None,
                    note=f"{r['sip_hz']:.2f} SIP/s, {r['scan_hz']:.2f} scans/s, "
                    f"{r['bytes_s']:.0f} B/s robot->host",
                )
            )
            emit(Figure(f"laser.{tag}.cpu", f"emulator CPU, laser {tag}", "%", value=r["cpu"]))


if __name__ == "__main__":
    main()
