"""Serve a `Firmware` over a pty (like a serial port) or TCP (like MobileSim on 8101).

One thread, one `select()` loop. Time is a `control.clock.ScaledClock`: simulated seconds run
`scale` times faster than real ones; the SIP period, watchdog and UART pacing count simulated
time.

pty facts (docs/platform-notes.md, pyserial): `tty.setraw` on the slave, and the slave fd stays
open in this process so a client can close/reopen the port without the master seeing EIO.

Unplug simulation (for fault tests): send **SIGUSR1** to the emulator process. It "pulls the
cable" for `unplug_seconds` (real time; CLI `--unplug-seconds`, default 3): pty mode closes the
master and slave fds and removes the `--link` symlink (the client's pyserial read then raises
SerialException, its write EIO, a reopen fails with ENOENT), then opens a *new* pty and points
the same link at it. TCP mode drops the client and stops listening for that long. **SIGUSR2**
plugs back in at once. The controller itself notices nothing on a serial unplug: it stays open,
its watchdog stops the robot after 2 s (docs/protocol.md §2.4), and a reconnecting client meets
a still-open robot that answers SYNC0 with SIPs (§2.2). (Over TCP a disconnect ends the
session, as in MS.)
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import logging
import math
import os
import select
import signal
import socket
import struct
import sys
import termios
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from types import FrameType
from typing import TYPE_CHECKING

from control.clock import ScaledClock

from .pacing import UartPacer

if TYPE_CHECKING:  # linetap uses the pty/TCP helpers without loading the firmware
    from .firmware import Firmware

log = logging.getLogger("sim_firmware.transport")

_STALE_INPUT = 2048  # bytes unread in the pty: nobody is listening -> drop like a real line
_MAX_WAIT = 0.5  # s real: upper bound on one select() so signals/timers are never starved


def open_pty(link: str | None = None) -> tuple[int, int, str]:
    """A raw pty pair (master non-blocking): (master, slave, slave path). With ``link``, a
    symlink to the slave, swapped in atomically (it never dangles half-made)."""
    m, s = os.openpty()
    tty.setraw(s)
    os.set_blocking(m, False)
    path = os.ttyname(s)
    if link:
        tmp = f"{link}.tmp{os.getpid()}"
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        os.symlink(path, tmp)
        os.replace(tmp, link)
    return m, s, path


def listen_tcp(host: str, port: int, backlog: int = 4) -> socket.socket:
    """A non-blocking listening TCP socket (port 0: the kernel picks one)."""
    ls = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    ls.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    ls.bind((host, port))
    ls.listen(backlog)
    ls.setblocking(False)
    return ls


def connect_client(target: str, timeout: float = 0.5) -> tuple[int, Callable[[], None]]:
    """Open a robot as its client: ``tcp://host:port`` (TCP_NODELAY) or a pty/device path (raw,
    not as the controlling tty). Returns a non-blocking fd and the call that closes it; raises
    OSError when nothing is there (yet)."""
    if target.startswith("tcp://"):
        host, _, port = target[len("tcp://") :].rpartition(":")
        s = socket.create_connection((host, int(port)), timeout=timeout)
        s.setblocking(False)
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return s.fileno(), s.close
    fd = os.open(target, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    with contextlib.suppress(OSError):
        tty.setraw(fd)
    return fd, partial(os.close, fd)


class PtyEndpoint:
    """A pty pair; the emulator owns the master and also holds the slave open."""

    def __init__(self, link: str | None = None) -> None:
        self.link = link
        self.master: int | None = None
        self.slave: int | None = None
        self.path = ""

    def open(self) -> str:
        self.master, self.slave, self.path = open_pty(self.link)
        log.info("pty %s%s", self.path, f" (link {self.link})" if self.link else "")
        return self.link or self.path

    @property
    def connected(self) -> bool:
        return self.master is not None

    def read_fds(self) -> list[int]:
        return [self.master] if self.master is not None else []

    def read(self, fd: int) -> bytes:
        try:
            return os.read(fd, 4096)
        except BlockingIOError:
            return b""
        except OSError as e:  # EIO only if every slave fd closed, which we prevent
            if e.errno != errno.EIO:
                raise
            return b""

    def write(self, data: bytes) -> None:
        if self.master is None or self.slave is None:
            return
        self._drop_stale_input()
        try:
            os.write(self.master, data)
        except BlockingIOError:
            pass  # pty full: nobody is reading; bytes are lost as on a real line
        except OSError as e:
            if e.errno != errno.EIO:
                raise

    def _drop_stale_input(self) -> None:
        assert self.slave is not None
        buf = fcntl.ioctl(self.slave, termios.FIONREAD, b"\0\0\0\0")
        if struct.unpack("i", buf)[0] > _STALE_INPUT:
            termios.tcflush(self.slave, termios.TCIFLUSH)

    def close(self, *, remove_link: bool = True) -> None:
        for fd in (self.master, self.slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.master = self.slave = None
        if remove_link and self.link:
            with contextlib.suppress(FileNotFoundError):
                if os.path.islink(self.link):
                    os.unlink(self.link)

    unplug = close

    def plug(self) -> None:
        path = self.open()
        log.info("replugged: %s", path)

    def drop_client(self) -> None:
        """Nothing to do on a serial line (CLOSE does not hang up a UART)."""


class TcpEndpoint:
    """Listening socket, one client at a time (MobileSim: one client per port, §7.1)."""

    def __init__(self, host: str, port: int) -> None:
        self.host, self.port = host, port
        self.listener: socket.socket | None = None
        self.client: socket.socket | None = None

    def open(self) -> str:
        self.listener = ls = listen_tcp(self.host, self.port)
        self.port = ls.getsockname()[1]  # port 0 -> the one the kernel chose
        log.info("listening on %s:%d", self.host, self.port)
        return f"{self.host}:{self.port}"

    @property
    def connected(self) -> bool:
        return self.client is not None

    def read_fds(self) -> list[int]:
        if self.client is not None:
            return [self.client.fileno()]
        return [self.listener.fileno()] if self.listener is not None else []

    def accept(self) -> bool:
        assert self.listener is not None
        try:
            c, addr = self.listener.accept()
        except BlockingIOError:
            return False
        c.setblocking(False)
        c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.client = c
        log.info("client connected from %s:%d", *addr[:2])
        return True

    def read(self, fd: int) -> bytes | None:
        """Bytes from the client; None when it has gone (EOF or reset)."""
        assert self.client is not None
        try:
            data = self.client.recv(4096)
        except BlockingIOError:
            return b""
        except OSError:
            return None
        return data or None

    def write(self, data: bytes) -> None:
        if self.client is None:
            return
        try:
            self.client.sendall(data)  # tiny packets; the socket buffer absorbs them
        except BlockingIOError:
            log.warning("client not reading; dropped %d bytes", len(data))
        except OSError:
            pass  # the next read reports the disconnect

    def drop_client(self) -> None:
        if self.client is not None:
            with contextlib.suppress(OSError):
                self.client.shutdown(socket.SHUT_RDWR)
            self.client.close()
            self.client = None
            log.info("client connection closed")

    def unplug(self) -> None:
        self.drop_client()
        if self.listener is not None:
            self.listener.close()
            self.listener = None

    def plug(self) -> None:
        self.open()

    def close(self) -> None:
        self.unplug()


Endpoint = PtyEndpoint | TcpEndpoint


@dataclass
class Unit:
    """One served robot: its firmware, its endpoint and its output pacer."""

    firmware: Firmware
    endpoint: Endpoint
    pacer: UartPacer
    closing: bool = False


@dataclass
class Runner:
    """The select loop around one Firmware and one endpoint, or several robots of one world
    (`more`: further firmware/endpoint pairs, stepped in lockstep with the first)."""

    firmware: Firmware
    endpoint: Endpoint
    clock: ScaledClock
    paced: bool = False  # release bytes at firmware.host_baud (10 bits/byte)
    unplug_seconds: float = 3.0
    more: list[tuple[Firmware, Endpoint]] = field(default_factory=list)
    _stop: bool = False
    _unplug_req: bool = False
    _plug_req: bool = False
    _replug_at: float | None = None  # monotonic
    exit_code: int = 0

    def __post_init__(self) -> None:
        pairs = [(self.firmware, self.endpoint), *self.more]
        self.units = [
            Unit(fw, ep, UartPacer(fw.host_baud if self.paced else None)) for fw, ep in pairs
        ]
        self.pacer = self.units[0].pacer

    # -- signals -------------------------------------------------------------------------------
    def _on_stop(self, signum: int, frame: FrameType | None) -> None:
        self._stop = True

    def _on_unplug(self, signum: int, frame: FrameType | None) -> None:
        self._unplug_req = True

    def _on_plug(self, signum: int, frame: FrameType | None) -> None:
        self._plug_req = True

    def install_signals(self) -> int:
        r, w = os.pipe()
        os.set_blocking(r, False)
        os.set_blocking(w, False)
        signal.set_wakeup_fd(w, warn_on_full_buffer=False)
        signal.signal(signal.SIGINT, self._on_stop)
        signal.signal(signal.SIGTERM, self._on_stop)
        signal.signal(signal.SIGUSR1, self._on_unplug)
        signal.signal(signal.SIGUSR2, self._on_plug)
        return r

    # -- loop ----------------------------------------------------------------------------------
    def announce(self, line: str) -> None:
        sys.stdout.write(line + "\n")
        sys.stdout.flush()

    def advance(self, now: float) -> None:
        """All firmwares up to `now`; several robots move one physics step at a time together,
        so each sees the others where they are."""
        if len(self.units) == 1:
            self.firmware.advance(now)
            return
        dt = self.firmware.physics_dt
        t = min(u.firmware.now for u in self.units)
        while t + dt <= now + 1e-9:
            t += dt
            for u in self.units:
                u.firmware.advance(t)

    def run(self, ready_line: str) -> int:
        wake_r = self.install_signals()
        self.announce(ready_line)
        clock = self.clock
        try:
            while not self._stop:
                self._handle_plug_requests()
                now = clock.now()
                self.advance(now)
                fds: dict[int, Unit] = {}
                deadline = math.inf
                for u in self.units:
                    self._pump_out(u, now)
                    deadline = min(deadline, u.firmware.next_deadline())
                    nxt = u.pacer.next_release()
                    if nxt is not None:
                        deadline = min(deadline, nxt)
                    fds.update((fd, u) for fd in u.endpoint.read_fds())
                if self._exit_requested():
                    break
                timeout = min(_MAX_WAIT, clock.real_delay(deadline - clock.now()))
                if self._replug_at is not None:
                    timeout = min(timeout, max(0.0, self._replug_at - time.monotonic()))
                try:
                    readable, _, _ = select.select([*fds, wake_r], [], [], timeout)
                except InterruptedError:
                    continue
                for fd in readable:
                    if fd == wake_r:
                        with contextlib.suppress(BlockingIOError):
                            os.read(wake_r, 512)
                    else:
                        self._on_readable(fds[fd], fd)
        finally:
            for u in self.units:
                u.endpoint.close()
            signal.set_wakeup_fd(-1)
            for u in self.units:
                s = u.firmware.stats
                log.info(
                    "exit: sessions=%d sips=%d commands=%d unknown=%d watchdog_trips=%d "
                    "dropped=%d laser_scans=%d",
                    s.sessions,
                    s.sips_sent,
                    s.commands,
                    s.unknown_commands,
                    s.watchdog_trips,
                    u.pacer.dropped,
                    s.laser_scans_sent,
                )
        return self.exit_code

    def _exit_requested(self) -> bool:
        """SIM_EXIT from a client (MobileSim exits with the given code, §7.2)."""
        for u in self.units:
            code = u.firmware.exit_requested
            if code is not None:
                log.warning("SIM_EXIT %d from a client: exiting (as MobileSim does)", code)
                self.exit_code = code & 0xFF
                return True
        return False

    def _on_readable(self, u: Unit, fd: int) -> None:
        ep, fw = u.endpoint, u.firmware
        if isinstance(ep, TcpEndpoint) and ep.client is None:
            ep.accept()
            return
        data = ep.read(fd)
        if data is None:  # TCP client gone: MS ends the session (§7.1)
            ep.drop_client()
            u.pacer.clear()
            fw.link_lost(self.clock.now())
            fw.data_to_send()
            u.closing = False
            return
        if data:
            fw.receive_data(data, self.clock.now())

    def _pump_out(self, u: Unit, now: float) -> None:
        fw, ep = u.firmware, u.endpoint
        if self.paced:
            u.pacer.baud = fw.host_baud
        out = fw.data_to_send()
        if fw.take_close_request():
            u.closing = True
        if not ep.connected:
            u.pacer.clear()  # cable out / no client: bytes go nowhere
            return
        if out:
            u.pacer.push(out, now)
        data = u.pacer.pop(now)
        if data:
            ep.write(data)
        if u.closing and not u.pacer.pending():
            ep.drop_client()  # MS closes the socket on CLOSE (§2.1 "end")
            u.closing = False

    def _handle_plug_requests(self) -> None:
        if self._unplug_req:
            self._unplug_req = False
            if self._replug_at is None:  # a second SIGUSR1 while out just extends the outage
                for u in self.units:
                    ep = u.endpoint
                    if isinstance(ep, TcpEndpoint) and ep.client is not None:
                        u.firmware.link_lost(self.clock.now())
                        u.firmware.data_to_send()
                    ep.unplug()
                    u.pacer.clear()
                # logged once the cable is really out: tests wait on this line
                log.warning("UNPLUG for %.1f s (SIGUSR1)", self.unplug_seconds)
            self._replug_at = time.monotonic() + self.unplug_seconds
        if self._plug_req or (self._replug_at is not None and time.monotonic() >= self._replug_at):
            self._plug_req = False
            if self._replug_at is not None:
                self._replug_at = None
                for u in self.units:
                    u.endpoint.plug()
                log.warning("REPLUG (cable back)")
