"""linetap: the fault-injecting relay over real ptys and TCP (fake robot and emulator)."""

from __future__ import annotations

import contextlib
import os
import select
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import serial

from protocol import (
    ClientConnection,
    ClientState,
    Connected,
    Packet,
    SipReceived,
    StreamDecoder,
)
from sim_firmware.linetap import Faults, Framer, TapControl, parse_faults, read_log
from sim_firmware.transport import connect_client, listen_tcp, open_pty

from .harness import Proc, address, start_emulator, start_tap, tcp_target, wait_for


class FakeRobot:
    """A pty whose master the test holds, reachable by a stable symlink (like the emulator)."""

    def __init__(self, link: Path) -> None:
        self.link = link
        self.master, self.slave, _ = open_pty(str(link))  # the emulator's own pty set-up

    def read(self, n: int, timeout: float = 5.0) -> bytes:
        buf = b""
        deadline = time.monotonic() + timeout
        while len(buf) < n and time.monotonic() < deadline:
            try:
                buf += os.read(self.master, n - len(buf))
            except BlockingIOError:
                time.sleep(0.005)
        return buf

    def write(self, data: bytes) -> None:
        os.write(self.master, data)

    def close(self) -> None:
        os.close(self.master)
        os.close(self.slave)
        self.link.unlink(missing_ok=True)


@pytest.fixture
def fake_robot(tmp_path: Path) -> Iterator[FakeRobot]:
    r = FakeRobot(tmp_path / "robot")
    yield r
    r.close()


@pytest.fixture
def tap(tmp_path: Path, fake_robot: FakeRobot) -> Iterator[Proc]:
    p = start_tap(
        str(fake_robot.link),
        link=tmp_path / "host",
        control=tmp_path / "ctl",
        log=tmp_path / "packets.csv",
        log_dir=tmp_path,
    )
    with TapControl(str(tmp_path / "ctl")) as c:
        wait_for(lambda: c.stats()["robot_connected"], 10, "tap to open the robot side")
    yield p
    assert p.stop() == 0


def _pkt(i: int) -> bytes:
    return Packet(0x32, bytes([i & 0xFF]) * 20).to_bytes()


def _read_serial(port: serial.Serial, n: int, timeout: float = 5.0) -> bytes:
    buf = b""
    deadline = time.monotonic() + timeout
    while len(buf) < n and time.monotonic() < deadline:
        buf += port.read(n - len(buf))
    return buf


def test_framer_keeps_every_byte() -> None:
    f = Framer()
    good = _pkt(1)
    bad = bytearray(_pkt(2))
    bad[-1] ^= 0xFF
    stream = b"\x00junk\xfa" + good + bytes(bad) + good[:5]
    chunks = f.feed(stream, 1.0)
    assert b"".join(c.data for c in chunks) + f._buf == stream
    assert [c.data for c in chunks if c.is_packet] == [good]
    late = f.flush_stale(2.0)  # the partial packet at the end is given up on, raw
    assert b"".join(c.data for c in late) == good[:5]


def _read_fd(fd: int, n: int) -> bytes:
    buf = b""
    while len(buf) < n and select.select([fd], [], [], 5.0)[0]:
        buf += os.read(fd, n - len(buf))
    return buf


def test_connect_client_opens_a_pty_or_a_tcp_robot(tmp_path: Path) -> None:
    """linetap's robot side, in-process: a raw non-blocking fd to a pty or a TCP port."""
    line = b"\xfa\xfb\r\n\x03\x11"  # CR, NL, ^C, XON: a cooked tty would change these
    with pytest.raises(OSError):
        connect_client(str(tmp_path / "robot"))  # nothing there yet
    master, slave = os.openpty()  # a cooked pty: connect_client makes it raw
    fd, close = connect_client(os.ttyname(slave))
    try:
        assert not os.get_blocking(fd)
        with pytest.raises(BlockingIOError):
            os.read(fd, 1)
        os.write(master, line)
        assert _read_fd(fd, len(line)) == line
        os.write(fd, line)
        assert _read_fd(master, len(line)) == line
    finally:
        close()
        os.close(master)
        os.close(slave)
    ls = listen_tcp("127.0.0.1", 0)
    port = ls.getsockname()[1]
    fd, close = connect_client(f"tcp://127.0.0.1:{port}")
    conn, _ = ls.accept()
    ls.close()
    try:
        assert not os.get_blocking(fd)
        with socket.socket(fileno=os.dup(fd)) as s:
            assert s.getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY)
        conn.sendall(line)
        assert _read_fd(fd, len(line)) == line
        close()
        assert conn.recv(16) == b""  # closed: the robot sees the end of the connection
    finally:
        conn.close()
    with pytest.raises(OSError):
        connect_client(f"tcp://127.0.0.1:{port}")  # nobody listens any more


def test_fault_spec_validation() -> None:
    assert parse_faults('{"checksum": 0.1}')["h2r"].checksum == 0.1
    assert parse_faults('{"r2h": {"drop": 1}}')["h2r"].drop == 0.0
    for bad in ('{"nosuch": 1}', '{"drop": -1}', '{"drop": "x"}', '{"drop": NaN}'):
        with pytest.raises(ValueError):
            parse_faults(bad)
    Faults().update({"garbage_len": 0.2})


def test_transparent_both_ways_and_unplug(tmp_path: Path, fake_robot: FakeRobot, tap: Proc) -> None:
    host = tmp_path / "host"
    assert tap.ready == f"PTY {host}"
    port = serial.Serial(str(host), 9600, timeout=0.05)
    stream = b"".join(_pkt(i) for i in range(50)) + b"\x01\x02garbage"
    fake_robot.write(stream)
    assert _read_serial(port, len(stream)) == stream
    port.write(stream)
    assert fake_robot.read(len(stream)) == stream
    # the relay's own latency (read of the last byte -> written on), for latency benches
    rows = [r for r in read_log(str(tmp_path / "packets.csv")) if r["t_out"] is not None]
    lag = sorted(r["t_out"] - r["t_last"] for r in rows)
    assert len(rows) == 100 and lag[-1] < 0.01, lag[-5:]
    print(f"\nlinetap relay latency: p50 {lag[50] * 1e6:.0f} us, max {lag[-1] * 1e6:.0f} us")

    with TapControl(str(tmp_path / "ctl")) as c:
        t0 = time.monotonic()
        c.unplug(1.0)
        # the daemon's side sees what a pulled USB adapter gives: read/write errors
        with pytest.raises(serial.SerialException):
            for _ in range(100):
                port.read(1)
                port.write(b"x")
        assert not host.exists()
        fake_robot.write(_pkt(9))  # lost: nobody there
        wait_for(host.exists, 5, "link to come back")
        assert time.monotonic() - t0 >= 0.95
        port.close()
        port = serial.Serial(str(host), 9600, timeout=0.05)
        fake_robot.write(_pkt(3))
        assert _read_serial(port, len(_pkt(3))) == _pkt(3)
        st = c.stats()
        assert st["counters"]["unplugs"] == 1
        assert st["stats"]["r2h"]["lost_unplugged"] >= len(_pkt(9))
    port.close()


def test_faults_are_applied_and_counted(tmp_path: Path, fake_robot: FakeRobot, tap: Proc) -> None:
    port = serial.Serial(str(tmp_path / "host"), 9600, timeout=0.05)
    n = 400
    with TapControl(str(tmp_path / "ctl")) as c:
        c.set("r2h", checksum=0.1, duplicate=0.05, drop=0.05, garbage=0.05, truncate=0.02)
        for i in range(n):
            fake_robot.write(_pkt(i))
        last = _pkt(n)
        wait_for(lambda: c.stats()["stats"]["r2h"]["packets"] >= n, 10, "tap to read them all")
        c.clear("r2h")
        fake_robot.write(last)  # a clean sentinel
        dec = StreamDecoder()
        got: list[Packet] = []

        def sentinel() -> bool:
            got.extend(dec.feed(port.read(4096)))
            return bool(got) and got[-1].payload[0] == n & 255

        wait_for(sentinel, 10, "sentinel packet")
        st = c.stats()["stats"]["r2h"]
    port.close()
    # every fault kind happened, at roughly its rate, and the decoder saw the damage
    assert 20 <= st["checksum_corrupted"] <= 65, st
    assert st["duplicated"] > 5 and st["dropped"] > 5 and st["garbage_bursts"] > 5, st
    assert dec.stats.bad_checksum >= st["checksum_corrupted"] * 0.9
    valid = n + 1 - st["dropped"] - st["checksum_corrupted"] - st["truncated"] + st["duplicated"]
    assert abs(len(got) - valid) <= st["garbage_bursts"] + st["truncated"] + 2  # ±collateral
    rows = read_log(str(tmp_path / "packets.csv"))
    r2h = [r for r in rows if r["dir"] == "r2h"]
    assert len(r2h) >= n
    assert all(r["t_out"] is None or r["t_out"] >= r["t_last"] >= r["t_first"] for r in r2h)
    assert sum(r["action"] == "drop" for r in r2h) == st["dropped"]


def test_delay_and_seeded_reproducibility(tmp_path: Path, fake_robot: FakeRobot, tap: Proc) -> None:
    port = serial.Serial(str(tmp_path / "host"), 9600, timeout=0.05)
    with TapControl(str(tmp_path / "ctl")) as c:
        c.set("r2h", delay=0.3)
        t0 = time.monotonic()
        fake_robot.write(_pkt(1))
        assert _read_serial(port, len(_pkt(1))) == _pkt(1)
        assert time.monotonic() - t0 >= 0.28
        c.clear()
    port.close()

    # same seed, same input -> the same faults
    def run() -> list[str]:
        from sim_firmware.linetap import LineTap, TapConfig

        t = LineTap(TapConfig(robot="/nonexistent", seed=42))
        t.faults["r2h"].update({"checksum": 0.3, "drop": 0.2, "duplicate": 0.2})
        out: list[str] = []
        t._write = lambda d, data, c, action: out.append(action)  # type: ignore[method-assign]
        for i in range(100):
            t._relay("r2h", _pkt(i))
        return out

    assert run() == run()


def test_robot_side_restart_is_followed(tmp_path: Path, fake_robot: FakeRobot, tap: Proc) -> None:
    port = serial.Serial(str(tmp_path / "host"), 9600, timeout=0.05)
    with TapControl(str(tmp_path / "ctl")) as c:
        before = c.stats()["counters"]["robot_reconnects"]
        fake_robot.close()  # emulator gone ...
        wait_for(lambda: not c.stats()["robot_connected"], 5, "robot side to drop")
        new = FakeRobot(tmp_path / "robot")  # ... and back, new pty at the same link
        try:
            wait_for(lambda: c.stats()["robot_connected"], 5, "robot side to come back")
            assert c.stats()["counters"]["robot_reconnects"] == before + 1
            new.write(_pkt(5))
            assert _read_serial(port, len(_pkt(5))) == _pkt(5)
        finally:
            new.close()
            fake_robot.master, fake_robot.slave = os.openpty()  # so the fixture can close it
    port.close()


def _handshake(port: serial.Serial, timeout: float = 10.0) -> tuple[ClientConnection, list[Packet]]:
    c = ClientConnection(enable_motors=True, sonar=True)
    c.start(time.monotonic())
    deadline = time.monotonic() + timeout
    sips = 0
    while time.monotonic() < deadline and sips < 5:
        port.write(c.data_to_send())
        for ev in c.receive_data(port.read(512), time.monotonic()) + c.tick(time.monotonic()):
            if isinstance(ev, SipReceived):
                sips += 1
            assert not isinstance(ev, Connected) or c.state is ClientState.CONNECTED
    port.write(c.data_to_send())
    assert c.state is ClientState.CONNECTED and sips >= 5, (c.state, sips)
    return c, []


def test_emulator_through_tap_with_faults(tmp_path: Path) -> None:
    sim = start_emulator(tmp_path / "sim", log_dir=tmp_path)
    tap = start_tap(
        str(tmp_path / "sim"),
        link=tmp_path / "host",
        control=tmp_path / "ctl",
        log_dir=tmp_path,
    )
    try:
        port = serial.Serial(address(tap), 9600, timeout=0.05)
        c, _ = _handshake(port)
        assert c.identity is not None and c.identity.name == "pioneer-sim"
        with TapControl(str(tmp_path / "ctl")) as ctl:
            ctl.set("both", checksum=0.1)
        t_end = time.monotonic() + 3.0
        sips = 0
        while time.monotonic() < t_end:
            port.write(c.data_to_send())
            sips += sum(
                isinstance(e, SipReceived) for e in c.receive_data(port.read(512), time.monotonic())
            )
        # ~10 SIP/s minus ~10 % corrupted; the host's decoder counted the bad ones
        assert 18 <= sips <= 32, sips
        with TapControl(str(tmp_path / "ctl")) as ctl:
            st = ctl.stats()["stats"]
        assert st["r2h"]["checksum_corrupted"] >= 1
        port.close()
    finally:
        tap.stop()
        sim.stop()


def test_tcp_both_sides(tmp_path: Path) -> None:
    sim = start_emulator(tcp=True, log_dir=tmp_path)
    tap = start_tap(tcp_target(sim), tcp=True, control=tmp_path / "ctl", log_dir=tmp_path)
    try:
        url = address(tap)
        assert url.startswith("socket://127.0.0.1:")
        port = serial.serial_for_url(url, timeout=0.05)
        c, _ = _handshake(port)
        assert c.identity is not None and c.identity.name == "MobileSim"
        with TapControl(str(tmp_path / "ctl")) as ctl:
            ctl.unplug(0.5)
            host, _, p = url[len("socket://") :].rpartition(":")
            with pytest.raises(OSError):
                socket.create_connection((host, int(p)), timeout=1).close()
            wait_for(lambda: not ctl.stats()["unplugged"], 5, "replug")
        port.close()
        port = serial.serial_for_url(url, timeout=0.05)  # same address again
        _handshake(port)
        port.close()
    finally:
        tap.stop()
        sim.stop()


def test_toggling_sides_under_traffic(tmp_path: Path, fake_robot: FakeRobot, tap: Proc) -> None:
    """Control commands that close an fd while its data is pending in the same select batch."""
    import threading

    stop = threading.Event()

    def chatter() -> None:
        while not stop.is_set():
            with contextlib.suppress(OSError):
                fake_robot.write(_pkt(1) * 10)
            time.sleep(0.001)

    th = threading.Thread(target=chatter, daemon=True)
    th.start()
    try:
        with TapControl(str(tmp_path / "ctl")) as c:
            for _ in range(30):
                c.robot(False)
                c.robot(True)
                c.unplug(0.01)
                c.plug()
            wait_for(lambda: c.stats()["robot_connected"], 5, "robot side back")
    finally:
        stop.set()
        th.join(2)
    assert tap.p.poll() is None, tap.text()[-2000:]
    assert "Traceback" not in tap.text()
