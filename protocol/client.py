"""Host-side connection state machine, sans-I/O (docs/protocol.md §2.1, §2.2, §2.3).

Drive it with `receive_data(data, now)` and `tick(now)`; drain `data_to_send()`.

Handshake (ARIA's algorithm, §2.2, made robust for a robot that restarts at SYNC0 on any
out-of-sequence packet as ARCOS is specified to, §2.1 notes):
* send SYNCn, wait `reply_timeout` for a packet with ID n; SYNC2's reply carries the identity;
* a SIP (0x32/0x33) means the robot is still open from an earlier session: send CLOSE (int 1),
  repeat it for every further SIP within `close_wait`, then restart at SYNC0;
* a late duplicate of the previous step's reply is ignored; ID 255/254 (controller reset)
  drops buffered input and restarts; any other ID restarts at SYNC0;
* no reply: SYNC0 is resent, SYNC1/SYNC2 restart at SYNC0 (a robot that lost our reply has
  already reset itself); at the 2nd miss in a row CLOSE (int 1) is sent first (ARIA sends it at
  several bauds; a robot still open but unheard stops instead of treating SYNC0 as PULSE);
  after 3 misses OPEN (int 1) is sent once to dislodge a robot synced but not open (ARIA);
* on a reply timeout the decoder first gives up on any pending candidate (`drop_partial`), so a
  reply hidden behind a garbage count byte is still found;
* every SYNC0 sent is one attempt; when `max_attempts` are used up -> HandshakeFailed.
Then OPEN (int 1), ENABLE 1 (if enable_motors), SONAR 1/0 and CONFIG (int 1), the CONFIG
request repeated every 200 ms for up to 1 s until a CONFIGpac arrives (§2.2 step 4).
Serial-only steps (WMS2 string, baud dumps, HOSTBAUD switch) belong to the link layer.
"""

from __future__ import annotations

import enum

from . import commands_si as si
from .commands import encode_command
from .config import CONFIG_ID, ConfigPacket
from .errors import ProtocolError
from .events import (
    ConfigReceived,
    Connected,
    EncoderReceived,
    Event,
    HandshakeFailed,
    OtherPacket,
    RobotWasOpen,
    SimStatReceived,
    SipReceived,
)
from .framing import Packet
from .packets import ENCODER_ID, RESET_IDS, SIMSTAT_ID, EncoderPacket, SimStat, SyncReply
from .sip import SIP_IDS, Sip
from .stream import StreamDecoder


class ClientState(enum.Enum):
    IDLE = "idle"
    SYNC0 = "sync0"  # SYNC0 sent, waiting for its echo
    SYNC1 = "sync1"
    SYNC2 = "sync2"  # SYNC2 sent, waiting for the identity
    CONNECTED = "connected"
    CLOSED = "closed"
    FAILED = "failed"


_SYNC_STATES_BY_N: dict[int, ClientState] = {
    0: ClientState.SYNC0,
    1: ClientState.SYNC1,
    2: ClientState.SYNC2,
}
_N_BY_STATE = {s: n for n, s in _SYNC_STATES_BY_N.items()}


class ClientConnection:
    def __init__(
        self,
        enable_motors: bool = True,
        sonar: bool = True,
        reply_timeout: float = 1.0,
        max_attempts: int = 8,
        *,
        close_wait: float = 0.2,
        config_retry: float = 0.2,
        config_timeout: float = 1.0,
        max_buffer: int = 4096,
    ) -> None:
        if max_attempts < 1 or reply_timeout <= 0:
            raise ValueError("max_attempts must be >= 1 and reply_timeout > 0")
        self.enable_motors = enable_motors
        self.sonar = sonar
        self.reply_timeout = reply_timeout
        self.max_attempts = max_attempts
        self.close_wait = close_wait
        self.config_retry = config_retry
        self.config_timeout = config_timeout
        self.state = ClientState.IDLE
        self.identity: SyncReply | None = None
        self.config: ConfigPacket | None = None
        self.attempts = 0  # SYNC0s sent
        self.failure: str | None = None
        self.decoder = StreamDecoder(max_buffer=max_buffer)
        self._out = bytearray()
        self._deadline = 0.0
        self._misses = 0
        self._dislodged = False
        self._closing_until: float | None = None  # still-open recovery window
        self._config_next: float | None = None
        self._config_until = 0.0

    # -- public API ------------------------------------------------------------------------
    def start(self, now: float) -> None:
        if self.state is not ClientState.IDLE:
            raise ProtocolError(f"start() in state {self.state.name}")
        self._send_sync0(now, "start")

    def data_to_send(self) -> bytes:
        out = bytes(self._out)
        self._out.clear()
        return out

    def send(self, cmd_bytes: bytes) -> None:
        if self.state is not ClientState.CONNECTED:
            raise ProtocolError(f"send() needs CONNECTED, state is {self.state.name}")
        self._out += cmd_bytes

    def close(self) -> None:
        """Queue STOP + CLOSE (p2os order, §2.1 "end"); the state becomes CLOSED."""
        if self.state is ClientState.CONNECTED:
            self._out += si.stop() + si.close()
        elif self.state in _N_BY_STATE:
            self._out += si.close()
        if self.state is not ClientState.FAILED:
            self.state = ClientState.CLOSED

    def tick(self, now: float) -> list[Event]:
        events: list[Event] = []
        self._timers(now, events)
        return events

    def receive_data(
        self, data: bytes, now: float, stop_after: frozenset[int] = frozenset()
    ) -> list[Event]:
        """Feed bytes; ``stop_after`` (packet IDs) leaves what follows the first such packet
        buffered for the next call (see ``StreamDecoder.feed``)."""
        events: list[Event] = []
        if self.state in (ClientState.IDLE, ClientState.CLOSED, ClientState.FAILED):
            return events
        self._timers(now, events)
        for p in self.decoder.feed(data, stop_after):
            if self.state is ClientState.CONNECTED:
                events.append(self._classify(p))
            elif self.state in _N_BY_STATE:
                self._on_sync_packet(p, now, events)
            # after FAILED/CLOSED (inside this chunk) remaining packets are dropped
        return events

    # -- handshake ---------------------------------------------------------------------------
    def _send_sync0(self, now: float, reason: str) -> bool:
        """Start (another) attempt; False (and FAILED) when attempts are exhausted."""
        if self.attempts >= self.max_attempts:
            self.state = ClientState.FAILED
            self.failure = f"handshake failed after {self.attempts} attempts: {reason}"
            return False
        self.attempts += 1
        self._closing_until = None
        self._send_sync(0, now)
        return True

    def _send_sync(self, n: int, now: float) -> None:
        self.state = _SYNC_STATES_BY_N[n]
        self._out += encode_command(n)  # §8.2: SYNCn without argument
        self._deadline = now + self.reply_timeout

    def _restart(self, now: float, reason: str, events: list[Event]) -> None:
        if not self._send_sync0(now, reason):
            events.append(HandshakeFailed(self.failure or reason))

    def _on_sync_packet(self, p: Packet, now: float, events: list[Event]) -> None:
        n = _N_BY_STATE[self.state]
        if p.id in SIP_IDS:  # §2.2: still open from an earlier session
            if self._closing_until is None:
                self._closing_until = now + self.close_wait
                events.append(RobotWasOpen())
            self._out += si.close()
            return
        if self._closing_until is not None:
            return  # draining the old session
        if p.id in RESET_IDS:
            self.decoder.reset()
            self._restart(now, f"controller reset packet {p.id:#04x}", events)
            return
        if p.id == n:
            self._misses = 0
            if n < 2:
                self._send_sync(n + 1, now)
                return
            try:
                identity = SyncReply.decode(p)
            except ProtocolError as e:
                self._restart(now, f"bad SYNC2 reply: {e}", events)
                return
            self._connect(identity, now, events)
            return
        if n > 0 and p.id == n - 1:
            return  # late duplicate of the previous reply
        if n == 0 and p.id in (1, 2):
            return  # stale reply from an abandoned attempt
        self._restart(now, f"unexpected packet {p.id:#04x} waiting for SYNC{n}", events)

    def _connect(self, identity: SyncReply, now: float, events: list[Event]) -> None:
        self.identity = identity
        self.state = ClientState.CONNECTED
        self._out += si.open_()  # §2.2 step 3: OPEN (int 1)
        if self.enable_motors:
            self._out += si.enable(True)  # motors are disabled after connecting (§2.1 step 4)
        self._out += si.sonar(self.sonar)
        self._out += si.config()  # §2.2 step 4
        self._config_next = now + self.config_retry
        self._config_until = now + self.config_timeout
        events.append(Connected(identity))

    def _timers(self, now: float, events: list[Event]) -> None:
        st = self.state
        if st is ClientState.CONNECTED:
            if self._config_next is not None and now >= self._config_next:
                if self.config is None and now < self._config_until:
                    self._out += si.config()
                    self._config_next = now + self.config_retry
                else:
                    self._config_next = None
            return
        if st not in _N_BY_STATE:
            return
        if self._closing_until is not None:
            if now >= self._closing_until:
                self._restart(now, "robot was still open", events)
            return
        if now < self._deadline:
            return
        # Handshake replies are tiny: a garbage count byte could make the decoder wait for a
        # whole "packet" made of many replies. Give up on it and look inside first (§1.7).
        for p in self.decoder.drop_partial():
            if self.state in _N_BY_STATE:
                self._on_sync_packet(p, now, events)
        if self.state is not st or now < self._deadline or self._closing_until is not None:
            return  # a reply was hiding behind the garbage
        n = _N_BY_STATE[st]
        self._misses += 1
        if self._misses == 2:
            # ARIA (§2.2) sends CLOSE at the 2nd miss: stops a robot that is still open but
            # whose SIPs do not reach us (our SYNC0s would otherwise act as PULSE keep-alives)
            self._out += si.close()
        if self._misses > 3 and not self._dislodged:
            self._dislodged = True
            self._out += si.open_()  # ARIA: dislodge a robot that is synced but not open
        self._restart(now, f"no reply to SYNC{n} within {self.reply_timeout} s", events)

    # -- connected ---------------------------------------------------------------------------
    def _classify(self, p: Packet) -> Event:
        pid = p.id
        try:
            if pid in SIP_IDS:
                return SipReceived(Sip.decode(p))
            if pid == CONFIG_ID:
                cfg = ConfigPacket.decode(p)
                self.config = cfg
                return ConfigReceived(cfg)
            if pid == ENCODER_ID:
                return EncoderReceived(EncoderPacket.decode(p))
            if pid == SIMSTAT_ID:
                return SimStatReceived(SimStat.decode(p))
        except ProtocolError as e:
            return OtherPacket(p, str(e))
        return OtherPacket(p)
