"""``faulty://`` wraps any pyserial port with linetap's seeded fault model, in-process."""

from __future__ import annotations

import serial

from protocol import commands_si as si
from sim_firmware.urlhandler import register
from sim_firmware.urlhandler.protocol_faulty import parse_faulty_url

register()


def _roundtrip(url: str, packets: list[bytes]) -> bytes:
    """Write through the fault layer into pyserial's loop:// and read it back (both ways)."""
    port = serial.serial_for_url(url, timeout=0)
    try:
        for p in packets:
            port.write(p)
        return bytes(port.read(4096))
    finally:
        port.close()


def test_inner_url_keeps_its_own_query() -> None:
    inner, own = parse_faulty_url("faulty://sim://office?seed=1&drop=0.5&time_scale=5&dir=r2h")
    assert inner == "sim://office?seed=1&time_scale=5"
    assert own == {"drop": "0.5", "dir": "r2h"}


def test_no_faults_pass_every_byte() -> None:
    packets = [si.vel(0.1 * i) for i in range(20)]
    assert _roundtrip("faulty://loop://", packets) == b"".join(packets)


def test_drop_everything_host_to_robot() -> None:
    assert _roundtrip("faulty://loop://?drop=1&dir=h2r", [si.pulse()] * 5) == b""


def test_seeded_bitflips_are_reproducible_and_per_packet() -> None:
    packets = [si.vel(0.01 * i) for i in range(200)]
    url = "faulty://loop://?flip=0.2&fault_seed=7&dir=h2r"
    a, b = _roundtrip(url, packets), _roundtrip(url, packets)
    assert a == b  # the same seed, the same faults
    clean = b"".join(packets)
    assert len(a) == len(clean) and a != clean
    got = [a[i : i + 9] for i in range(0, len(a), 9)]
    changed = sum(p != q for p, q in zip(packets, got, strict=True))
    assert 20 <= changed <= 60  # ~20 % of 200 packets, each with one bit flipped
