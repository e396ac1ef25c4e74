"""Helpers for the firmware tests: a real `python -m sim_firmware` process, real pty / TCP links,
and a pump that drives the protocol package's ClientConnection over them."""

from __future__ import annotations

import contextlib
import json
import select
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import serial

from protocol import ClientConnection, Event, Packet, StreamDecoder

REPO = Path(__file__).resolve().parents[2]
TIMEOUT = 10.0  # generous: every wait polls for an event, never a fixed sleep


def wait_for(pred: Callable[[], bool], timeout: float = TIMEOUT, poll: float = 0.02) -> None:
    end = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > end:
            raise AssertionError("timed out waiting for condition")
        time.sleep(poll)


@dataclass
class SimProcess:
    proc: subprocess.Popen[str]
    ready: str
    stderr_path: Path

    @property
    def where(self) -> str:
        return self.ready.split(" ", 1)[1]

    def stderr(self) -> str:
        return self.stderr_path.read_text()

    def send_signal(self, sig: int) -> None:
        self.proc.send_signal(sig)

    def stop(self, sig: int = signal.SIGTERM) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout=TIMEOUT)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise


def start_sim(tmp_path: Path, *args: str) -> SimProcess:
    err = tmp_path / f"sim-{time.monotonic_ns()}.err"
    with err.open("w") as ef:
        proc = subprocess.Popen(
            [sys.executable, "-m", "sim_firmware", *args],
            cwd=REPO,
            stdout=subprocess.PIPE,
            stderr=ef,
            text=True,
        )
    assert proc.stdout is not None
    r, _, _ = select.select([proc.stdout], [], [], TIMEOUT)
    line = proc.stdout.readline().strip() if r else ""
    if not line:
        proc.kill()
        proc.wait()
        raise AssertionError(f"simulator not ready: {err.read_text()}")
    return SimProcess(proc, line, err)


@pytest.fixture
def sim_factory(tmp_path: Path) -> Iterator[Callable[..., SimProcess]]:
    procs: list[SimProcess] = []

    def make(*args: str) -> SimProcess:
        sp = start_sim(tmp_path, *args)
        procs.append(sp)
        return sp

    yield make
    for sp in procs:
        with contextlib.suppress(Exception):
            sp.stop()


def wall_world(tmp_path: Path, wall_x: float = 2.0) -> str:
    """Start at the origin facing +x, one long wall across x = wall_x (known sonar geometry)."""
    path = tmp_path / "wall.json"
    path.write_text(
        json.dumps(
            {
                "format": 1,
                "name": "wall",
                "start": [0.0, 0.0, 0.0],
                "segments": [[wall_x, -20.0, wall_x, 20.0]],
            }
        )
    )
    return str(path)


class Link:
    """Raw byte link (pty via pyserial, or TCP) + StreamDecoder; records packets with times."""

    def __init__(self, where: str, tcp: bool = False) -> None:
        self.tcp = tcp
        self.sock: socket.socket | None = None
        self.ser: serial.Serial | None = None
        if tcp:
            host, port = where.rsplit(":", 1)
            self.sock = socket.create_connection((host, int(port)), timeout=TIMEOUT)
            self.sock.setblocking(False)
        else:
            self.ser = serial.Serial(where, 9600, timeout=0)
        self.decoder = StreamDecoder()
        self.packets: list[tuple[float, Packet]] = []
        self.eof = False
        self.last_write = time.monotonic()

    def write(self, data: bytes) -> None:
        if not data:
            return
        self.last_write = time.monotonic()
        if self.sock is not None:
            self.sock.sendall(data)
        else:
            assert self.ser is not None
            self.ser.write(data)

    def read(self, wait: float = 0.02) -> bytes:
        if self.sock is not None:
            r, _, _ = select.select([self.sock], [], [], wait)
            if not r:
                return b""
            try:
                data = self.sock.recv(4096)
            except (BlockingIOError, ConnectionResetError):
                data = b""
            if not data:
                self.eof = True
            return data
        assert self.ser is not None
        r, _, _ = select.select([self.ser.fileno()], [], [], wait)
        return self.ser.read(4096) if r else b""

    def poll(self, wait: float = 0.02) -> list[Packet]:
        data = self.read(wait)
        now = time.monotonic()
        got = self.decoder.feed(data)
        self.packets.extend((now, p) for p in got)
        return got

    def expect(self, pid: int, timeout: float = TIMEOUT) -> Packet:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for p in self.poll():
                if p.id == pid:
                    return p
        raise AssertionError(f"no packet 0x{pid:02X} within {timeout} s")

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
        if self.ser is not None:
            self.ser.close()


@dataclass
class Client:
    """ClientConnection (protocol package) pumped over a Link."""

    link: Link
    conn: ClientConnection = field(default_factory=ClientConnection)
    events: list[tuple[float, Event]] = field(default_factory=list)

    def start(self) -> None:
        self.conn.start(time.monotonic())
        self.flush()

    def flush(self) -> None:
        self.link.write(self.conn.data_to_send())

    def pump(self, wait: float = 0.02) -> list[Event]:
        data = self.link.read(wait)
        now = time.monotonic()
        evs = self.conn.receive_data(data, now) if data else []
        evs += self.conn.tick(now)
        self.events.extend((now, e) for e in evs)
        self.flush()
        return evs

    def until(self, pred: Callable[[Event], bool], timeout: float = TIMEOUT) -> Event:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for e in self.pump():
                if pred(e):
                    return e
        raise AssertionError(f"no matching event within {timeout} s; state {self.conn.state}")

    def send(self, data: bytes) -> None:
        self.conn.send(data)
        self.flush()


def is_a(cls: type) -> Callable[[Any], bool]:
    return lambda e: isinstance(e, cls)
