"""Robot link, the I/O shell around ``protocol.session.RobotSession``: one pyserial
``serial_for_url`` port (device, pty, ``socket://``, ``sim://``, ``faulty://``), reads and writes,
reconnect with backoff. Everything the protocol decides (handshake, geometry, SIP interpretation,
loss detection, keep-alive, baud switch) is the session's; this module only moves bytes and
carries out the session's ``SwitchBaud`` and ``LinkDown``.

Runs on the loop thread: ``service(until)`` reads until the given (simulated) time and returns the
session's events (``LinkUp``, ``Sensed``, ``LinkDown``, ...) plus ``StateChanged`` notices. After
a loss the port is closed and re-opened with exponential backoff until the robot is back.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import logging
import math
import os
import select
import threading
import time
from dataclasses import dataclass
from typing import Literal

import serial
import serial.urlhandler.protocol_socket

from control.clock import ScaledClock
from protocol import ConfigPacket, RobotParams, SyncReply
from protocol.session import (
    LinkDown,
    LinkUp,
    RobotSession,
    Sensed,
    SessionCounters,
    SessionEvent,
    SessionSettings,
    SwitchBaud,
)

from .config import LAB_HANDLERS, LAB_SCHEMES, BridgeConfig

log = logging.getLogger(__name__)

LinkState = Literal["disconnected", "connecting", "connected", "refused"]
READ_SLICE = 0.02  # wall seconds per blocking wait, so signals are noticed quickly
READ_CHUNK = 4096
DEVICE_POLL = 0.2  # s between stat() calls while the device path is absent (unplugged)
REFUSED_MAX = 1.0  # s, backoff cap while a socket:// robot refuses connections (cheap to retry)


def _direct_port_types() -> tuple[type, ...]:
    """pyserial port classes whose ``read``/``write`` are ``select`` + ``os.read``/``os.write``
    on ``fileno()`` (a device or pty on POSIX, ``socket://``). For these the per-cycle read and
    write go to the descriptor directly: pyserial's own layers (a second ``select``, ``Timeout``
    objects) cost 15-50 us per call with the daemon's cold caches (bench/README.md, issue 13).
    The lab's ``sim://`` and ``faulty://`` handlers are not among them."""
    types: list[type] = [serial.urlhandler.protocol_socket.Serial]
    with contextlib.suppress(ImportError):  # not on Windows
        types.append(importlib.import_module("serial.serialposix").Serial)
    return tuple(types)


_DIRECT_TYPES = _direct_port_types()


@dataclass
class LinkSettings:
    url: str
    baud: int = 9600
    switch_baud: int = 0
    enable_motors: bool = True
    sonar: bool = True
    handshake_timeout: float = 1.0
    sip_timeout: float = 1.0
    reconnect_min: float = 0.2
    reconnect_max: float = 5.0
    model: str = "auto"  # "auto" or a protocol.ROBOT_PARAMS name (forced geometry)
    refresh: float = 0.5  # s, re-send motion commands at least this often (§2.4)

    @classmethod
    def from_config(cls, cfg: BridgeConfig) -> LinkSettings:
        """The link of ``cfg``'s ``[robot]`` and ``[link]`` sections."""
        r, lk = cfg.robot, cfg.link
        return cls(
            url=r.port,
            baud=r.baud,
            switch_baud=r.switch_baud,
            enable_motors=r.enable_motors,
            sonar=r.sonar,
            handshake_timeout=lk.handshake_timeout,
            sip_timeout=lk.sip_timeout,
            reconnect_min=lk.reconnect_min,
            reconnect_max=lk.reconnect_max,
            model=r.model,
            refresh=lk.refresh,
        )

    @property
    def is_serial(self) -> bool:
        return "://" not in self.url  # socket://, rfc2217:// ... have no baud to switch

    def session(self) -> SessionSettings:
        return SessionSettings(
            enable_motors=self.enable_motors,
            sonar=self.sonar,
            handshake_timeout=self.handshake_timeout,
            sip_timeout=self.sip_timeout,
            model=self.model,
            switch_baud=self.switch_baud if self.is_serial else 0,
            refresh=self.refresh,
        )


@dataclass(frozen=True, slots=True)
class StateChanged:
    """The link state changed (for status lines; the logic reacts to LinkUp / LinkDown)."""

    state: LinkState
    detail: str


LinkEvent = SessionEvent | StateChanged


class RobotLink:
    def __init__(self, settings: LinkSettings, clock: ScaledClock) -> None:
        self.s = settings
        self.clock = clock
        self.session = RobotSession(settings.session())
        self.state: LinkState = "disconnected"
        self.detail = "not connected yet"
        self.sip_wall = 0.0  # time.monotonic() of the newest SIP's arrival
        self._port: serial.SerialBase | None = None
        self._fd: int | None = None  # for select(); None if the URL handler has none
        self._direct = False  # read/write self._fd directly (see _direct_port_types)
        self._next_attempt = -math.inf
        self._backoff = settings.reconnect_min
        self._waiting_device = False  # polling an absent device path (see _schedule_retry)
        self._events: list[LinkEvent] = []
        self._sensed = False

    # --- what the session knows ---------------------------------------------------------------

    @property
    def connected(self) -> bool:
        return self.state == "connected"

    @property
    def identity(self) -> SyncReply | None:
        return self.session.identity

    @property
    def params(self) -> RobotParams | None:
        return self.session.params

    @property
    def robot_config(self) -> ConfigPacket | None:
        return self.session.robot_config

    @property
    def baud(self) -> int | None:
        return self.session.baud

    @property
    def counters(self) -> SessionCounters:
        return self.session.counters

    @property
    def last_sip(self) -> float:
        return self.session.last_sip

    # --- public -----------------------------------------------------------------------------

    def service(
        self, until: float, stop: threading.Event | None = None, return_on_sip: bool = False
    ) -> list[LinkEvent]:
        """Do link work (reconnect, handshake, reads) until simulated time ``until``, or until a
        SIP was handled when ``return_on_sip``. Returns what happened, in order."""
        self._events, self._sensed = [], False
        while stop is None or not stop.is_set():
            now = self.clock.now()
            if self.state in ("disconnected", "refused"):
                if self._waiting_device and now >= self._next_attempt:
                    if self._device_absent():  # one stat(); no open() until it is back
                        self._next_attempt = now + DEVICE_POLL
                        continue
                    self._waiting_device = False
                    log.info("%s is back", self.s.url)
                    self._next_attempt = now
                if now >= self._next_attempt:
                    self._open(now)
                    continue
                if not self.clock.sleep_until(min(until, self._next_attempt), stop):
                    break
                if self.clock.now() >= until:
                    break
                continue
            self._absorb(self.session.tick(now))
            if self.state in ("disconnected", "refused"):
                continue
            self.flush()
            remaining = until - now
            if remaining <= 0:
                break
            self._read(min(self.clock.to_wall(remaining), READ_SLICE))
            if return_on_sip and self._sensed:
                break
        return self._events

    def flush(self) -> bool:
        """Write what the session has queued (commands of this cycle, handshake, keep-alive)."""
        if self._port is None:
            return False
        data = self.session.data_to_send()
        if not data:
            return True
        try:
            if self._direct and self._fd is not None:
                self._write_direct(self._fd, data)
            else:
                self._port.write(data)
        except (serial.SerialException, OSError) as e:
            self._absorb(self.session.lost(f"write failed: {e}", self.clock.now()))
            return False
        return True

    def _write_direct(self, fd: int, data: bytes) -> None:
        """One ``os.write``; what the kernel did not take (a full buffer) goes through pyserial's
        ``write``, which waits for the port up to its write timeout."""
        assert self._port is not None
        try:
            n = os.write(fd, data)
        except BlockingIOError:
            n = 0
        if n < len(data):
            self._port.write(data[n:])

    def close(self, reason: str = "shutdown") -> None:
        """Orderly: zero velocity, STOP, CLOSE through the session, written before the port
        closes (write() hands every byte to the kernel; no tcdrain, it could hang)."""
        self.session.close()
        if self._port is not None:
            with contextlib.suppress(serial.SerialException, OSError):
                self._port.write(self.session.data_to_send())
        self._close_port()
        self._set_state("disconnected", reason)

    # --- internals --------------------------------------------------------------------------

    def _absorb(self, events: list[SessionEvent]) -> None:
        for ev in events:
            self._events.append(ev)
            if isinstance(ev, Sensed):
                self._sensed = True
            elif isinstance(ev, LinkUp):
                self._backoff = self.s.reconnect_min
                ident = ev.identity
                self._set_state(
                    "connected",
                    f"{ident.name} ({ident.robot_class} {ident.subclass}) on {self.s.url}",
                )
            elif isinstance(ev, LinkDown):
                self._drop(ev)
            elif isinstance(ev, SwitchBaud):
                self._switch_baud(ev)

    def _set_state(self, state: LinkState, detail: str) -> None:
        changed = state != self.state
        self.state, self.detail = state, detail
        if changed:
            quiet = state in ("connecting", "connected") or detail == "shutdown"
            (log.info if quiet else log.warning)("link %s: %s", state, detail)
            self._events.append(StateChanged(state, detail))

    def _open(self, now: float) -> None:
        scheme = self.s.url.split("://", 1)[0] if "://" in self.s.url else ""
        if scheme in LAB_SCHEMES and LAB_HANDLERS not in serial.protocol_handler_packages:
            serial.protocol_handler_packages.append(LAB_HANDLERS)
        try:
            port = serial.serial_for_url(
                self.s.url, baudrate=self.s.baud, timeout=0, write_timeout=0.5, exclusive=True
            )
        except (serial.SerialException, OSError, ValueError) as e:
            refused = isinstance(e.__context__ or e, ConnectionRefusedError) or (
                "refused" in str(e).lower()
            )
            self._schedule_retry(now, f"cannot open {self.s.url}: {e}", refused=refused)
            return
        self._port = port
        try:
            self._fd = port.fileno()
        except (AttributeError, NotImplementedError, io.UnsupportedOperation, OSError):
            self._fd = None
        self._direct = self._fd is not None and type(port) in _DIRECT_TYPES
        with contextlib.suppress(serial.SerialException, OSError):
            port.reset_input_buffer()
        self.session.open(now, self.s.baud if self.s.is_serial else None)
        self._set_state("connecting", f"syncing with {self.s.url}")
        self.flush()

    def _device_absent(self) -> bool:
        """The port is a path that does not exist (cable out, pty gone, dangling symlink)."""
        return self.s.is_serial and not os.path.exists(self.s.url)

    def _schedule_retry(self, now: float, why: str, *, refused: bool = False) -> None:
        """Absent device path: stat it every DEVICE_POLL and open as soon as it is back (the
        outage length does not matter). Otherwise (robot silent, handshake refused, ...):
        exponential backoff, so a dead robot costs no CPU."""
        if self._device_absent():
            self._backoff = self.s.reconnect_min  # an absent device is not a failing robot
            if self.detail != why:
                log.warning("%s; waiting for %s to reappear", why, self.s.url)
            self.detail = why
            self._waiting_device = True
            self._next_attempt = now + DEVICE_POLL
            return
        self._waiting_device = False
        delay = min(self._backoff, REFUSED_MAX) if refused else self._backoff
        if self.detail != why:
            log.warning("%s; retrying in %.2g s", why, delay)
        self.detail = why
        self._next_attempt = now + delay
        self._backoff = min(self._backoff * 2.0, self.s.reconnect_max)

    def _close_port(self) -> None:
        if self._port is not None:
            with contextlib.suppress(serial.SerialException, OSError):
                self._port.close()
        self._port, self._fd = None, None

    def _drop(self, ev: LinkDown) -> None:
        """The session gave up on this connection: write its STOP + CLOSE (best effort), close
        the port; the next ``service`` retries after the backoff."""
        if self._port is not None:
            with contextlib.suppress(serial.SerialException, OSError):
                self._port.write(self.session.data_to_send())
        self._close_port()
        self._set_state("refused" if ev.refused else "disconnected", ev.reason)
        self._schedule_retry(self.clock.now(), ev.reason)

    def _switch_baud(self, ev: SwitchBaud) -> None:
        """§2.6: what is queued (HOSTBAUD) goes out at the old rate, then the port changes."""
        port = self._port
        if port is None or not self.flush():
            return
        try:
            port.flush()
            port.baudrate = ev.rate
        except (serial.SerialException, OSError, ValueError) as e:
            what = "restore" if ev.restore else "switch"
            self._absorb(self.session.lost(f"baud {what} failed: {e}", self.clock.now()))
            return
        if not ev.restore:
            log.info("switched to %d baud, waiting for the robot", ev.rate)

    def _read(self, wall_timeout: float) -> None:
        """Wait (select on the fd, port timeout stays 0) then take everything available.
        Setting ``port.timeout`` per read would re-run tcsetattr every time (pyserial)."""
        port = self._port
        assert port is not None
        try:
            if self._fd is not None:
                if not select.select([self._fd], [], [], max(wall_timeout, 0.0))[0]:
                    return
                if self._direct:
                    try:
                        data = os.read(self._fd, READ_CHUNK)
                    except BlockingIOError:
                        return
                    if not data:  # readable, nothing to read: the device or peer is gone
                        raise serial.SerialException("end of file (device disconnected?)")
                else:
                    data = port.read(READ_CHUNK)  # timeout 0: what is there; b"" -> EOF raises
            else:  # URL handlers without a file descriptor (rfc2217://, loop://)
                end = time.monotonic() + wall_timeout
                data = b""
                while not data and time.monotonic() < end:
                    data = port.read(max(1, port.in_waiting))
                    if not data:
                        time.sleep(0.002)
        except (serial.SerialException, OSError, ValueError) as e:
            self._absorb(self.session.lost(f"read failed: {e}", self.clock.now()))
            return
        if data:
            events = self.session.receive(data, self.clock.now())
            if any(isinstance(e, Sensed) for e in events):
                self.sip_wall = time.monotonic()  # CLOCK_MONOTONIC stamp for telemetry latency
            self._absorb(events)
            self.flush()
