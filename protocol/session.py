"""One robot session, sans-I/O, shaped like h11's ``Connection`` (https://h11.readthedocs.io).

``RobotSession`` is everything the host knows about the robot link except the port itself: the
``ClientConnection`` handshake, the geometry choice from the SYNC2 identity, the SIP interpreter,
the sonar ring, the keep-alive/command reflector (§2.4), loss detection (SIP timeout, controller
reset notice, failed or refused handshake) and the §2.6 baud-switch decision. It is long-lived:
``open(now)`` starts a new connection on a freshly opened port; a loss returns it to
``DISCONNECTED`` and the I/O shell reconnects (bridge/link.py).

Inputs: ``open(now, baud)``, ``receive(data, now)``, ``tick(now)``, ``drive(v, w, motion, now)``,
``stop()``, ``estop()``, ``lost(reason, now)`` (the transport failed), ``close()``.
Outputs: the events returned by those calls (``LinkUp``, ``Sensed``, ``LinkDown``,
``SwitchBaud``) and ``data_to_send()``. Every command the host sends goes through it; the shell
writes ``data_to_send()`` and nothing else. Time is passed in (simulated seconds); no I/O here.
"""

from __future__ import annotations

import enum
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

from . import commands_si as si
from .client import ClientConnection, ClientState
from .commands import HOSTBAUD_RATES, Command, encode_command
from .config import ConfigPacket
from .errors import ProtocolError
from .events import ConfigReceived, Connected, Event, HandshakeFailed, OtherPacket, SipReceived
from .framing import Packet
from .geometry import ROBOT_PARAMS, RobotParams, params_for
from .interpreter import RobotState, SipInterpreter
from .laser import LASER_IDS, LaserPacket, LaserScan, LaserScanAssembler
from .packets import RESET_IDS, SyncReply
from .reflector import Reflector
from .sip import SIP_IDS
from .sonar_ring import SonarRing

log = logging.getLogger(__name__)

SIP_PERIOD = 0.1  # s, ARCOS/MobileSim default SIP cycle (§2.5)
BAUD_PROBE = 0.9  # s (§2.6): wait this long for any packet at the new rate, else go back
PROBE_PULSE = 0.1  # s between PULSEs while probing the new rate
SIMULATOR_NAMES = ("mobilesim", "amrisim")  # SYNC2 names of simulators with a simulated laser
# The laser set-up asked of a simulator: -90..+90 deg at 1 deg, extended packets.
LASER_START_DEG, LASER_END_DEG, LASER_RES_CENTIDEG = -90, 90, 100


class SessionState(enum.Enum):
    DISCONNECTED = "disconnected"  # no port, or the last connection was lost
    CONNECTING = "connecting"  # handshake running
    CONNECTED = "connected"  # identified, geometry chosen; SIPs expected
    CLOSED = "closed"  # close() was called (shutdown); terminal


# The one table of state transitions: (state, input) -> next state. Anything else is a bug.
_TRANSITIONS: dict[tuple[SessionState, str], SessionState] = {
    (SessionState.DISCONNECTED, "open"): SessionState.CONNECTING,
    (SessionState.CONNECTING, "identified"): SessionState.CONNECTED,
    (SessionState.CONNECTING, "lost"): SessionState.DISCONNECTED,
    (SessionState.CONNECTED, "lost"): SessionState.DISCONNECTED,
    (SessionState.DISCONNECTED, "lost"): SessionState.DISCONNECTED,
    (SessionState.DISCONNECTED, "close"): SessionState.CLOSED,
    (SessionState.CONNECTING, "close"): SessionState.CLOSED,
    (SessionState.CONNECTED, "close"): SessionState.CLOSED,
    (SessionState.CLOSED, "close"): SessionState.CLOSED,
}


@dataclass(frozen=True, slots=True)
class LinkUp:
    """Handshake done and the geometry chosen; OPEN, ENABLE, SONAR and CONFIG are queued."""

    identity: SyncReply
    params: RobotParams
    t: float


@dataclass(frozen=True, slots=True)
class Sensed:
    """One SIP, interpreted (SI units); the sonar ring is already updated."""

    state: RobotState
    t: float


@dataclass(frozen=True, slots=True)
class Scanned:
    """One whole laser scan (simulators only, see ``SIMULATOR_NAMES``)."""

    scan: LaserScan
    t: float


@dataclass(frozen=True, slots=True)
class LinkDown:
    """The connection is gone; STOP + CLOSE are queued (best effort: the robot may still hear
    us). ``refused``: the robot answered but its geometry is unknown (retry with backoff)."""

    reason: str
    t: float
    refused: bool = False
    reset_notice: bool = False  # the robot's controller announced a reset (§2.1)


@dataclass(frozen=True, slots=True)
class SwitchBaud:
    """Write ``data_to_send()`` at the current rate, then set the port to ``rate``. If that
    fails, call ``lost()``."""

    rate: int
    restore: bool = False  # going back: the robot did not answer at the new rate


SessionEvent = LinkUp | Sensed | Scanned | LinkDown | SwitchBaud


@dataclass(frozen=True)
class SessionSettings:
    enable_motors: bool = True
    sonar: bool = True
    handshake_timeout: float = 1.0
    sip_timeout: float = 1.0
    model: str = "auto"  # "auto" or a protocol.ROBOT_PARAMS name (forced geometry)
    switch_baud: int = 0  # §2.6: switch to this rate when the CONFIGpac allows it (0 = never)
    refresh: float = 0.5  # s, reflector: re-send motion commands at least this often


@dataclass
class SessionCounters:
    losses: int = 0
    handshake_failures: int = 0
    connects: int = 0
    bad_checksum: int = 0
    bad_length: int = 0
    junk_bytes: int = 0


_DECODER_STATS = ("bad_checksum", "bad_length", "junk_bytes")


def choose_params(identity: SyncReply, model: str = "auto") -> RobotParams | str:
    """Geometry for this robot, or the reason to refuse it (§2.2 step 3: SYNC2 carries name,
    class, subclass). ``model`` forces a geometry (warning on disagreement)."""
    cls, sub = identity.robot_class.strip(), identity.subclass.strip()
    if model != "auto":
        forced = params_for(model)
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
        known = ", ".join(sorted(ROBOT_PARAMS))
        return f"unknown robot subclass {sub!r} (known: {known}); set robot.model to override"


class RobotSession:
    def __init__(self, settings: SessionSettings | None = None) -> None:
        self.s = settings or SessionSettings()
        self.state = SessionState.DISCONNECTED
        self.identity: SyncReply | None = None
        self.params: RobotParams | None = None
        self.robot_config: ConfigPacket | None = None  # CONFIGpac of this connection
        self.ring: SonarRing | None = None
        self.baud: int | None = None  # current host rate (None: not a serial line)
        self.counters = SessionCounters()
        self.last_sip = -math.inf
        self.reset_notice = False  # the last loss was a controller reset notice (§2.1)
        self.reflector = Reflector(self.s.refresh)
        self._client: ClientConnection | None = None
        self._interp: SipInterpreter | None = None
        self._out = bytearray()
        self._base: dict[str, int] = {}  # decoder counters of earlier connections
        self._probe: tuple[float, int] | None = None  # (deadline, old rate) after a switch
        self._rx_since_switch = False
        self._last_pulse = -math.inf
        self._laser = LaserScanAssembler()
        # laser packets are decoded off the hot path: a SIP and a scan's packets arrive in the
        # same read, and the command for that SIP must not wait for ~0.5 ms of laser decoding
        self._laser_raw: list[Packet] = []
        # packet handlers while connected, by event type: the {id: decoder} table lives in
        # ClientConnection._classify; this maps what it produced to what the session does
        self._handlers: dict[type, Callable[[Event, float, list[SessionEvent]], None]] = {
            SipReceived: self._on_sip,
            ConfigReceived: self._on_config,
            OtherPacket: self._on_other,
        }

    # --- state ------------------------------------------------------------------------------

    @property
    def connected(self) -> bool:
        return self.state is SessionState.CONNECTED

    @property
    def sip_period(self) -> float:
        """SIP cycle of this robot in seconds (CONFIGpac ``sip_cycle`` is in ms; MobileSim may
        report 10, which is not its real pace)."""
        cfg = self.robot_config
        if cfg is not None and cfg.sip_cycle and cfg.sip_cycle >= 20:
            return cfg.sip_cycle / 1000.0
        return SIP_PERIOD

    def _go(self, event: str) -> None:
        try:
            self.state = _TRANSITIONS[(self.state, event)]
        except KeyError:
            raise ProtocolError(f"session: {event!r} in state {self.state.name}") from None

    # --- inputs -----------------------------------------------------------------------------

    def open(self, now: float, baud: int | None = None) -> None:
        """A port was opened (``baud``: its rate, None if it has none): start the handshake."""
        self._go("open")
        self.baud = baud
        self._probe = None
        self._client = ClientConnection(
            enable_motors=self.s.enable_motors,
            sonar=self.s.sonar,
            reply_timeout=self.s.handshake_timeout,
        )
        self._client.start(now)
        self._pull()

    def receive(self, data: bytes, now: float) -> list[SessionEvent]:
        client = self._client
        out: list[SessionEvent] = []
        if client is None:
            return out
        self._rx_since_switch = True
        try:
            # hot path: stop framing at the SIP; what came with it is taken by the next tick()
            events = client.receive_data(data, now, stop_after=SIP_IDS)
        except ProtocolError as e:  # should not happen: the decoder never raises on input
            log.warning("protocol error: %s", e)
            return out
        self._handle(events, now, out)
        self._update_decoder_stats()
        self._pull()
        return out

    def tick(self, now: float) -> list[SessionEvent]:
        """Timers: handshake retries, CONFIG retries, SIP timeout, baud probe."""
        out: list[SessionEvent] = []
        client = self._client
        if client is None:
            return out
        if client.decoder.buffered:  # the rest of the last read (see receive)
            self._handle(client.receive_data(b"", now), now, out)
            self._update_decoder_stats()
            if self._client is None:
                self._pull()
                return out
        self._decode_laser(now, out)
        self._handle(client.tick(now), now, out)
        if self.connected:
            self._check_probe(now, out)
            if self.connected and now - self.last_sip > self.s.sip_timeout:
                self._lose(f"no SIP for {self.s.sip_timeout:g} s", now, out)
        self._pull()
        return out

    def drive(self, v: float, w: float, motion: bool, now: float) -> None:
        """This cycle's velocity (m/s, rad/s): VEL/RVEL when changed or due, else PULSE."""
        if self.connected:
            for cmd in self.reflector.cycle(v, w, motion, now):
                self._out += cmd

    def stop(self) -> None:
        if self.connected:
            self._out += si.stop()

    def estop(self) -> None:
        if self.connected:
            self._out += si.estop()

    def lost(self, reason: str, now: float) -> list[SessionEvent]:
        """The transport failed (read/write error, EOF, baud change refused)."""
        out: list[SessionEvent] = []
        if self._client is not None:
            self._lose(reason, now, out)
        return out

    def close(self) -> None:
        """Orderly end: zero velocity, STOP, CLOSE (through the client), once."""
        client = self._client
        if client is not None:
            if client.state is ClientState.CONNECTED:
                client.send(si.vel(0.0) + si.rvel(0.0))
            client.close()
            self._pull()
        self._detach()
        self._go("close")

    def data_to_send(self) -> bytes:
        out = bytes(self._out)
        self._out.clear()
        return out

    # --- internals --------------------------------------------------------------------------

    def _pull(self) -> None:
        if self._client is not None:
            self._out += self._client.data_to_send()

    def _detach(self) -> None:
        self._update_decoder_stats()
        self._base = {n: getattr(self.counters, n) for n in _DECODER_STATS}
        self._client, self._interp, self.ring, self._probe = None, None, None, None
        self._laser_raw = []

    def _lose(
        self,
        reason: str,
        now: float,
        out: list[SessionEvent],
        *,
        count: bool = True,
        refused: bool = False,
    ) -> None:
        """Drop this connection: best-effort STOP + CLOSE (the robot may still hear us even if
        we cannot hear it, and our SYNC0 retries would be PULSEs feeding its watchdog)."""
        if count and self.connected:
            self.counters.losses += 1
        self._detach()
        self._out.clear()  # whatever the dead connection still had queued
        self._out += si.stop() + si.close()
        self._go("lost")
        out.append(LinkDown(reason, now, refused=refused, reset_notice=self.reset_notice))

    def _handle(self, events: list[Event], now: float, out: list[SessionEvent]) -> None:
        for ev in events:
            if self._client is None:
                return
            handler = self._handlers.get(type(ev))
            if handler is not None:
                handler(ev, now, out)
            elif isinstance(ev, Connected):
                self._on_connected(ev.identity, now, out)
            elif isinstance(ev, HandshakeFailed):
                self.counters.handshake_failures += 1
                self._lose(f"handshake failed: {ev.reason}", now, out, count=False)

    def _on_sip(self, ev: Event, now: float, out: list[SessionEvent]) -> None:
        assert isinstance(ev, SipReceived)
        if self._interp is None:
            return
        state = self._interp.update(ev.sip)
        self.last_sip = now
        if self.ring is not None:
            self.ring.update(state.sonar, now)
        out.append(Sensed(state, now))

    def _on_config(self, ev: Event, now: float, out: list[SessionEvent]) -> None:
        assert isinstance(ev, ConfigReceived)
        self.robot_config = ev.cfg
        self._maybe_switch_baud(ev.cfg, now, out)

    def _on_other(self, ev: Event, now: float, out: list[SessionEvent]) -> None:
        assert isinstance(ev, OtherPacket)
        if ev.packet.id in LASER_IDS:
            self._laser_raw.append(ev.packet)  # decoded by the next tick()
        elif ev.packet.id in RESET_IDS and self.connected:
            # the robot rebooted under us: link loss, resync (§2.1)
            self.reset_notice = True
            self._lose(f"robot controller reset (packet {ev.packet.id:#04x})", now, out)

    def _decode_laser(self, now: float, out: list[SessionEvent]) -> None:
        raw, self._laser_raw = self._laser_raw, []
        for packet in raw:
            try:
                scan = self._laser.feed(LaserPacket.decode(packet))
            except ProtocolError as e:
                log.debug("bad laser packet: %s", e)
                continue
            if scan is not None:
                out.append(Scanned(scan, now))

    def _on_connected(self, identity: SyncReply, now: float, out: list[SessionEvent]) -> None:
        self.identity = identity
        choice = choose_params(identity, self.s.model)
        if isinstance(choice, str):  # refuse: CLOSE, report, the shell retries with backoff
            self.params = None
            self.counters.handshake_failures += 1
            self._lose(f"refused {identity.name!r}: {choice}", now, out, count=False, refused=True)
            return
        params = choice
        self.reset_notice = False
        self.params = params
        self.robot_config = None
        self._interp = SipInterpreter(params)
        self.ring = SonarRing(len(params.sonars), params.sonar_max_range)
        self.reflector.reset()
        self.last_sip = now  # the first SIP must come within sip_timeout
        self.counters.connects += 1
        self._go("identified")
        out.append(LinkUp(identity, params, now))
        self._start_laser(identity)

    def _start_laser(self, identity: SyncReply) -> None:
        """A simulator (MobileSim/AMRISim over TCP) has a laser only if asked for: ask for one
        scan per SIP. A real controller (a serial line) never gets these commands (35-38 mean
        other things there)."""
        if self.baud is not None or identity.name.strip().lower() not in SIMULATOR_NAMES:
            return
        self._laser.reset()
        self._pull()  # after OPEN, ENABLE, SONAR, CONFIG
        for cmd, arg in (
            (Command.SIM_LRF_SET_FOV_START, LASER_START_DEG),
            (Command.SIM_LRF_SET_FOV_END, LASER_END_DEG),
            (Command.SIM_LRF_SET_RES, LASER_RES_CENTIDEG),
            (Command.SIM_LRF_ENABLE, 2),
        ):
            self._out += encode_command(cmd, arg)

    # --- §2.6 baud switch: serial only, CONFIGpac AUTOBAUD == 2, higher rate configured ------

    def _maybe_switch_baud(self, cfg: ConfigPacket, now: float, out: list[SessionEvent]) -> None:
        target, old = self.s.switch_baud, self.baud
        if not (cfg.reset_baud == 2 and target and old and target > old):
            return
        self._pull()
        self._out += encode_command(Command.HOSTBAUD, HOSTBAUD_RATES.index(target))
        self.baud = target
        self._rx_since_switch = False
        self._probe = (now + BAUD_PROBE, old)
        self._last_pulse = -math.inf  # the first tick PULSEs at the new rate
        log.info("switching to %d baud, waiting for the robot", target)
        out.append(SwitchBaud(target))

    def _check_probe(self, now: float, out: list[SessionEvent]) -> None:
        if self._probe is None:
            return
        deadline, old = self._probe
        if self._rx_since_switch:
            self._probe = None
            log.info("robot answers at %d baud", self.baud)
        elif now >= deadline:
            self._probe = None
            log.warning("no answer at %d baud, back to %d", self.baud, old)
            self.baud = old
            self.last_sip = now
            out.append(SwitchBaud(old, restore=True))
        elif now - self._last_pulse >= PROBE_PULSE:
            self._last_pulse = now
            self._out += si.pulse()

    def _update_decoder_stats(self) -> None:
        if self._client is None:
            return
        stats = self._client.decoder.stats
        for name in _DECODER_STATS:
            setattr(self.counters, name, self._base.get(name, 0) + getattr(stats, name))


__all__ = [
    "BAUD_PROBE",
    "SIP_PERIOD",
    "LinkDown",
    "LinkUp",
    "RobotSession",
    "Scanned",
    "Sensed",
    "SessionCounters",
    "SessionEvent",
    "SessionSettings",
    "SessionState",
    "SwitchBaud",
    "choose_params",
]
