"""Robot link: one pyserial ``serial_for_url`` transport (device, pty, ``socket://``), the
``protocol.ClientConnection`` handshake, optional baud switch, loss detection and reconnect.

Runs on the loop thread: ``service(until)`` reads until the given (simulated) time, feeding bytes to
the client state machine and calling ``on_sip`` for every SIP. Loss = read/write error, EOF, a
failed handshake, or no SIP for ``sip_timeout`` (§2.4); then the port is closed and re-opened with
exponential backoff until the robot is back.
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import os
import select
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import serial

from protocol import (
    ROBOT_PARAMS,
    ClientConnection,
    ClientState,
    Command,
    ConfigPacket,
    ConfigReceived,
    Connected,
    Event,
    HandshakeFailed,
    OtherPacket,
    Packet,
    ProtocolError,
    RobotParams,
    RobotState,
    SipInterpreter,
    SipReceived,
    SyncReply,
    commands_si,
    encode_command,
    params_for,
)
from protocol.laser import LASER_IDS, LaserPacket, LaserScan, LaserScanAssembler

from .clock import ScaledClock
from .config import BAUD_RATES

log = logging.getLogger(__name__)

LinkState = Literal["disconnected", "connecting", "connected", "refused"]
READ_SLICE = 0.02  # wall seconds per blocking wait, so signals are noticed quickly
READ_CHUNK = 4096
BAUD_PROBE = 0.9  # §2.6: wait this long for any packet at the new rate, else go back
DEVICE_POLL = 0.2  # s between stat() calls while the device path is absent (unplugged)
RESET_IDS = (0xFE, 0xFF)  # §2.1: microcontroller reset notice; ARIA drops the connection
REFUSED_MAX = 1.0  # s, backoff cap while a socket:// robot refuses connections (cheap to retry)
SIMULATOR_NAMES = ("mobilesim", "amrisim")  # SYNC2 names of simulators with a simulated laser
# The laser set-up the daemon asks a simulator for: -90..+90 deg at 1 deg, extended packets.
LASER_START_DEG, LASER_END_DEG, LASER_RES_CENTIDEG = -90, 90, 100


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

    @property
    def is_serial(self) -> bool:
        return "://" not in self.url  # socket://, rfc2217:// ... have no baud to switch


@dataclass
class LinkCounters:
    losses: int = 0
    handshake_failures: int = 0
    connects: int = 0
    bad_checksum: int = 0
    bad_length: int = 0
    junk_bytes: int = 0


class RobotLink:
    def __init__(
        self,
        settings: LinkSettings,
        clock: ScaledClock,
        on_sip: Callable[[RobotState, float], None],
        on_state: Callable[[LinkState, str], None] | None = None,
    ) -> None:
        self.s = settings
        self.clock = clock
        self.on_sip = on_sip
        self.on_state = on_state
        self.state: LinkState = "disconnected"
        self.detail = "not connected yet"
        self.identity: SyncReply | None = None
        self.robot_config: ConfigPacket | None = None  # CONFIGpac of this connection
        self.params: RobotParams | None = None
        self.baud: int | None = None
        self.counters = LinkCounters()
        self.last_sip = -math.inf
        self.sip_arrived = False  # a SIP was handled since the loop last looked
        self.sip_wall = 0.0  # time.monotonic() of the newest SIP's arrival
        self._port: serial.SerialBase | None = None
        self._fd: int | None = None  # for select(); None if the URL handler has none
        self._client: ClientConnection | None = None
        self._interp: SipInterpreter | None = None
        self._next_attempt = -math.inf
        self._backoff = settings.reconnect_min
        self._waiting_device = False  # polling an absent device path (see _schedule_retry)
        self.reset_notice = False  # the last loss was a controller reset notice (§2.1)
        self._baud_probe: tuple[float, int] | None = None  # (deadline, old baud)
        self._rx_since_switch = False
        self._last_pulse = -math.inf
        self._base: dict[str, int] = {}  # decoder counters of earlier connections
        # whole laser scans (simulators only): called with the scan and the daemon time
        self.on_laser: Callable[[LaserScan, float], None] | None = None
        self._laser = LaserScanAssembler()

    # --- public -----------------------------------------------------------------------------

    @property
    def connected(self) -> bool:
        return self.state == "connected"

    def service(
        self, until: float, stop: threading.Event | None = None, return_on_sip: bool = False
    ) -> None:
        """Do link work (reconnect, handshake, reads) until simulated time ``until``, or until a
        SIP was handled when ``return_on_sip`` (``sip_arrived`` tells; the caller clears it)."""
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
                    return
                if self.clock.now() >= until:
                    return
                continue
            self._housekeeping(now)
            if self.state in ("disconnected", "refused"):
                continue
            remaining = until - now
            if remaining <= 0:
                return
            self._read(min(self.clock.to_wall(remaining), READ_SLICE))
            if return_on_sip and self.sip_arrived:
                return

    def send(self, data: bytes) -> bool:
        """Queue one command (only while connected) and write it out now."""
        if self._client is None or not self.connected:
            return False
        self._client.send(data)
        return self._flush()

    def close(self, reason: str = "shutdown") -> None:
        """Orderly: STOP + CLOSE through the client, written before the port closes."""
        if self._client is not None and self._port is not None:
            if self._client.state == ClientState.CONNECTED:
                self._client.send(commands_si.vel(0.0))
                self._client.send(commands_si.rvel(0.0))
            self._client.close()
            self._flush()  # write() hands every byte to the kernel; no tcdrain (it could hang)
        self._drop(reason, count=False)

    # --- internals --------------------------------------------------------------------------

    def _set_state(self, state: LinkState, detail: str) -> None:
        changed = state != self.state
        self.state, self.detail = state, detail
        if changed:
            quiet = state in ("connecting", "connected") or detail == "shutdown"
            (log.info if quiet else log.warning)("link %s: %s", state, detail)
            if self.on_state is not None:
                self.on_state(state, detail)

    def _open(self, now: float) -> None:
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
        self.baud = self.s.baud if self.s.is_serial else None
        self._baud_probe = None
        self._client = ClientConnection(
            enable_motors=self.s.enable_motors,
            sonar=self.s.sonar,
            reply_timeout=self.s.handshake_timeout,
        )
        with contextlib.suppress(serial.SerialException, OSError):
            port.reset_input_buffer()
        self._client.start(now)
        self._set_state("connecting", f"syncing with {self.s.url}")
        self._flush()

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

    def _drop(self, reason: str, *, count: bool = True, state: LinkState = "disconnected") -> None:
        """Best-effort STOP + CLOSE (the robot may still hear us even if we cannot hear it,
        and our SYNC0 retries would be PULSEs feeding its watchdog), then close the port;
        the next ``service`` retries after the backoff."""
        was = self.state
        if self._port is not None and reason != "shutdown":
            with contextlib.suppress(serial.SerialException, OSError):
                self._port.write(commands_si.stop() + commands_si.close())
        self._update_decoder_stats()
        self._base = {
            n: getattr(self.counters, n) for n in ("bad_checksum", "bad_length", "junk_bytes")
        }
        if self._port is not None:
            with contextlib.suppress(serial.SerialException, OSError):
                self._port.close()
        self._port, self._client, self._interp, self._fd = None, None, None, None
        if count and was == "connected":
            self.counters.losses += 1
        self._set_state(state, reason)
        self._schedule_retry(self.clock.now(), reason)

    def _flush(self) -> bool:
        if self._client is None or self._port is None:
            return False
        data = self._client.data_to_send()
        if not data:
            return True
        try:
            self._port.write(data)
        except (serial.SerialException, OSError) as e:
            self._drop(f"write failed: {e}")
            return False
        return True

    def _read(self, wall_timeout: float) -> None:
        """Wait (select on the fd, port timeout stays 0) then take everything available.
        Setting ``port.timeout`` per read would re-run tcsetattr every time (pyserial)."""
        port = self._port
        assert port is not None
        try:
            if self._fd is not None:
                if not select.select([self._fd], [], [], max(wall_timeout, 0.0))[0]:
                    return
                data = port.read(READ_CHUNK)  # timeout 0: what is there; b"" -> EOF raises
            else:  # URL handlers without a file descriptor (rfc2217://, loop://)
                end = time.monotonic() + wall_timeout
                data = b""
                while not data and time.monotonic() < end:
                    data = port.read(max(1, port.in_waiting))
                    if not data:
                        time.sleep(0.002)
        except (serial.SerialException, OSError, ValueError) as e:
            self._drop(f"read failed: {e}")
            return
        if data:
            self._receive(data)

    def _receive(self, data: bytes) -> None:
        client = self._client
        assert client is not None
        now = self.clock.now()
        self._rx_since_switch = True
        try:
            events = client.receive_data(data, now)
        except ProtocolError as e:  # should not happen: the decoder never raises on input
            log.warning("protocol error: %s", e)
            return
        self._handle(events, now)
        self._update_decoder_stats()
        self._flush()

    def _housekeeping(self, now: float) -> None:
        client = self._client
        if client is None:
            return
        self._handle(client.tick(now), now)
        if self._client is None:
            return
        if self.state == "connected":
            self._check_baud_probe(now)
            if now - self.last_sip > self.s.sip_timeout:
                self._drop(f"no SIP for {self.s.sip_timeout:g} s")
                return
        self._flush()

    def _handle(self, events: list[Event], now: float) -> None:
        for ev in events:
            if self._client is None:
                return
            if isinstance(ev, SipReceived):
                if self._interp is None:
                    continue
                state = self._interp.update(ev.sip)
                self.last_sip = now
                self.sip_arrived = True
                self.sip_wall = time.monotonic()  # CLOCK_MONOTONIC stamp for telemetry latency
                self.on_sip(state, now)
            elif isinstance(ev, Connected):
                self._connected(ev.identity, now)
            elif isinstance(ev, ConfigReceived):
                self.robot_config = ev.cfg
                self._maybe_switch_baud(ev.cfg, now)
            elif isinstance(ev, HandshakeFailed):
                self.counters.handshake_failures += 1
                self._drop(f"handshake failed: {ev.reason}", count=False)
            elif isinstance(ev, OtherPacket) and ev.packet.id in LASER_IDS:
                self._laser_packet(ev.packet, now)
            elif (
                isinstance(ev, OtherPacket)
                and ev.packet.id in RESET_IDS
                and self.state == "connected"
            ):  # the robot rebooted under us: link loss, resync (§2.1)
                self.reset_notice = True
                self._drop(f"robot controller reset (packet {ev.packet.id:#04x})")

    def _laser_packet(self, packet: Packet, now: float) -> None:
        try:
            scan = self._laser.feed(LaserPacket.decode(packet))
        except ProtocolError as e:
            log.debug("bad laser packet: %s", e)
            return
        if scan is not None and self.on_laser is not None:
            self.on_laser(scan, now)

    def _start_laser(self, identity: SyncReply) -> None:
        """A simulator (MobileSim/AMRISim over TCP) has a laser only if asked for: ask for one
        scan per SIP. A real controller never gets these commands (35-38 mean other things)."""
        if self.s.is_serial or identity.name.strip().lower() not in SIMULATOR_NAMES:
            return
        self._laser.reset()
        for cmd, arg in (
            (Command.SIM_LRF_SET_FOV_START, LASER_START_DEG),
            (Command.SIM_LRF_SET_FOV_END, LASER_END_DEG),
            (Command.SIM_LRF_SET_RES, LASER_RES_CENTIDEG),
            (Command.SIM_LRF_ENABLE, 2),
        ):
            self.send(encode_command(cmd, arg))

    def _select_params(self, identity: SyncReply) -> RobotParams | str:
        """Geometry for this robot, or the reason to refuse it (§2.2 step 3: SYNC2 carries
        name, class, subclass). ``robot.model`` forces a geometry (warning on disagreement)."""
        known = ", ".join(sorted(ROBOT_PARAMS))
        cls, sub = identity.robot_class.strip(), identity.subclass.strip()
        if self.s.model != "auto":
            forced = params_for(self.s.model)
            if cls.lower() != "pioneer" or sub.lower() != forced.name:
                log.warning(
                    "robot says class %r subclass %r; using %s geometry (robot.model)",
                    cls,
                    sub,
                    forced.name,
                )
            return forced
        if cls.lower() != "pioneer":
            return f"unknown robot class {cls!r} (expected 'Pioneer'); set robot.model to override"
        try:
            return params_for(sub)
        except ProtocolError:
            return f"unknown robot subclass {sub!r} (known: {known}); set robot.model to override"

    def _connected(self, identity: SyncReply, now: float) -> None:
        self.identity = identity
        choice = self._select_params(identity)
        if isinstance(choice, str):  # refuse: CLOSE (in _drop), report, retry with backoff
            self.params = None
            self.counters.handshake_failures += 1
            self._drop(f"refused {identity.name!r}: {choice}", count=False, state="refused")
            return
        params = choice
        self.reset_notice = False
        self.identity, self.params = identity, params
        self.robot_config = None
        self._interp = SipInterpreter(params)
        self.last_sip = now  # the first SIP must come within sip_timeout
        self._backoff = self.s.reconnect_min
        self.counters.connects += 1
        self._set_state(
            "connected",
            f"{identity.name} ({identity.robot_class} {identity.subclass}) on {self.s.url}",
        )
        self._start_laser(identity)

    # --- §2.6 baud switch: serial only, CONFIGpac AUTOBAUD == 2, higher rate configured --------

    def _maybe_switch_baud(self, cfg: ConfigPacket, now: float) -> None:
        autobaud = cfg.reset_baud
        target = self.s.switch_baud
        if not (self.s.is_serial and autobaud == 2 and target and self.baud and target > self.baud):
            return
        port = self._port
        assert port is not None and self._client is not None
        old = self.baud
        self._client.send(encode_command(Command.HOSTBAUD, BAUD_RATES.index(target)))
        if not self._flush():
            return
        try:
            port.flush()
            port.baudrate = target
        except (serial.SerialException, OSError, ValueError) as e:
            self._drop(f"baud switch failed: {e}")
            return
        self.baud = target
        self._rx_since_switch = False
        self._baud_probe = (now + BAUD_PROBE, old)
        self.send(commands_si.pulse())
        log.info("switched to %d baud, waiting for the robot", target)

    def _check_baud_probe(self, now: float) -> None:
        if self._baud_probe is None or self._port is None:
            return
        deadline, old = self._baud_probe
        if self._rx_since_switch:
            self._baud_probe = None
            log.info("robot answers at %d baud", self.baud)
        elif now >= deadline:
            self._baud_probe = None
            log.warning("no answer at %d baud, back to %d", self.baud, old)
            try:
                self._port.baudrate = old
            except (serial.SerialException, OSError, ValueError) as e:
                self._drop(f"baud restore failed: {e}")
                return
            self.baud = old
            self.last_sip = now
        elif now - self._last_pulse >= 0.1:
            self._last_pulse = now
            self.send(commands_si.pulse())

    def _update_decoder_stats(self) -> None:
        if self._client is None:
            return
        stats = self._client.decoder.stats
        for name in ("bad_checksum", "bad_length", "junk_bytes"):
            setattr(self.counters, name, self._base.get(name, 0) + getattr(stats, name))
