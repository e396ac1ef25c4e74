"""Robot-side handshake state machine (sans-I/O): what ARCOS / MobileSim do on the wire.

Fact sheet §2.1 (sequence), §2.2 (what ARIA expects), §10 "Robot-side emulator" 1-2 and 7.

    WAIT --SYNC0/echo--> SYNC1 --SYNC1/echo--> SYNC2 --SYNC2/identity--> SYNCED --OPEN--> OPEN
      ^                                                                                 |
      +------------------------------------- CLOSE ---------------------------------------+

* Junk before SYNC0 (ARIA writes ``WMS2\\r`` on serial, §2.2 step 1) is skipped by the decoder.
* During the handshake any out-of-sequence or corrupt packet restarts at "expect SYNC0"
  (the specified ARCOS behaviour quoted in MobileSim's source, §2.1 notes). A SYNC0 received in
  the middle of the handshake is answered at once (restart + echo), as a client that retries
  SYNC0 after a lost echo expects.
* CLOSE before sync is ignored (ARIA sends it at several bauds to shake a robot loose, §2.2).
* OPEN is accepted with or without its int argument (ARIA int 1, p2os none, §9.1 #3).
* While OPEN, ID 0 is PULSE. SYNC0 and PULSE are the same bytes, so a client that restarts its
  handshake against a still-open robot just keeps receiving SIPs and must send CLOSE (§2.2, §10).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from .commands import CommandPacket, decode_command
from .errors import ProtocolError
from .framing import Packet
from .packets import SyncReply
from .stream import StreamDecoder

SYNC0, SYNC1, SYNC2 = 0, 1, 2
OPEN, CLOSE = 1, 2


class ServerState(enum.Enum):
    WAIT = "wait"  # expecting SYNC0
    SYNC1 = "sync1"  # SYNC0 echoed, expecting SYNC1
    SYNC2 = "sync2"  # SYNC1 echoed, expecting SYNC2
    SYNCED = "synced"  # identity sent, expecting OPEN
    OPEN = "open"  # servers running: commands flow, the owner sends SIPs


@dataclass(frozen=True)
class Opened:
    """OPEN received after a complete handshake (§2.1 step 4)."""


@dataclass(frozen=True)
class CommandReceived:
    """A command while OPEN (ID 0 here is PULSE)."""

    cmd: CommandPacket


@dataclass(frozen=True)
class Closed:
    """CLOSE received while OPEN; the state is back to WAIT (§2.1 "end")."""


@dataclass(frozen=True)
class HandshakeReset:
    """The handshake restarted at "expect SYNC0" (out-of-sequence or corrupt packet)."""

    reason: str


ServerEvent = Opened | CommandReceived | Closed | HandshakeReset


@dataclass
class ServerStats:
    packets: int = 0
    handshakes: int = 0  # SYNC2 replies sent
    opens: int = 0
    closes: int = 0
    resets: int = 0
    ignored: int = 0  # packets dropped in WAIT / undecodable commands


@dataclass
class ServerConnection:
    """Robot end of the link. Feed bytes with :meth:`receive_data`, drain :meth:`data_to_send`."""

    identity: SyncReply
    max_buffer: int = 4096
    state: ServerState = ServerState.WAIT
    last_packet_time: float | None = None  # time of the last valid packet (watchdog, §2.4)
    stats: ServerStats = field(default_factory=ServerStats)

    def __post_init__(self) -> None:
        self._decoder = StreamDecoder(max_buffer=self.max_buffer)
        self._out = bytearray()

    @property
    def decoder(self) -> StreamDecoder:
        return self._decoder

    # -- I/O boundary -------------------------------------------------------------------------
    def data_to_send(self) -> bytes:
        out = bytes(self._out)
        self._out.clear()
        return out

    def send(self, packet_bytes: bytes) -> None:
        """Queue an already framed packet (SIP, CONFIGpac, ...)."""
        self._out += packet_bytes

    def reset(self, reason: str = "link reset") -> list[ServerEvent]:
        """Forget the session (e.g. TCP client gone): back to WAIT, drop partial input."""
        was_open = self.state is ServerState.OPEN
        self.state = ServerState.WAIT
        self._decoder = StreamDecoder(max_buffer=self.max_buffer)
        self._out.clear()
        return [Closed()] if was_open else []

    def receive_data(self, data: bytes, now: float) -> list[ServerEvent]:
        events: list[ServerEvent] = []
        if self.state is ServerState.OPEN:
            for p in self._decoder.feed(data):
                self._on_packet(p, now, events)
            return events
        # Handshake: feed byte by byte so a corrupt packet resets in stream order (§2.1 notes).
        for i in range(len(data)):
            bad_before = self._bad_count()
            packets = self._decoder.feed(data[i : i + 1])
            if self._bad_count() != bad_before and self.state is not ServerState.WAIT:
                self._restart("corrupt packet during handshake", events)
            for p in packets:
                self._on_packet(p, now, events)
            if self.state is ServerState.OPEN and i + 1 < len(data):
                for p in self._decoder.feed(data[i + 1 :]):
                    self._on_packet(p, now, events)
                break
        return events

    # -- internals -----------------------------------------------------------------------------
    def _bad_count(self) -> int:
        s = self._decoder.stats
        return s.bad_checksum + s.bad_length + s.overflow

    def _restart(self, reason: str, events: list[ServerEvent]) -> None:
        self.state = ServerState.WAIT
        self.stats.resets += 1
        events.append(HandshakeReset(reason))

    def _echo(self, pid: int) -> None:
        self._out += Packet(pid, b"").to_bytes()  # §2.1 steps 1-2: ID-only echo

    def _on_packet(self, p: Packet, now: float, events: list[ServerEvent]) -> None:
        self.stats.packets += 1
        self.last_packet_time = now
        st = self.state
        if st is ServerState.OPEN:
            self._on_open_packet(p, events)
            return
        if p.id == SYNC0:
            if st is not ServerState.WAIT:
                self._restart(f"SYNC0 while in {st.value}", events)
            self._echo(SYNC0)
            self.state = ServerState.SYNC1
        elif st is ServerState.WAIT:
            self.stats.ignored += 1  # CLOSE/OPEN/junk before sync: stay silent (§2.2)
        elif st is ServerState.SYNC1 and p.id == SYNC1:
            self._echo(SYNC1)
            self.state = ServerState.SYNC2
        elif st is ServerState.SYNC2 and p.id == SYNC2:
            self._out += self.identity.to_packet().to_bytes()  # §2.1 step 3
            self.stats.handshakes += 1
            self.state = ServerState.SYNCED
        elif st is ServerState.SYNCED and p.id == OPEN:
            self.state = ServerState.OPEN
            self.stats.opens += 1
            events.append(Opened())
        else:
            self._restart(f"packet 0x{p.id:02X} while in {st.value}", events)

    def _on_open_packet(self, p: Packet, events: list[ServerEvent]) -> None:
        if p.id == CLOSE:
            self.state = ServerState.WAIT
            self.stats.closes += 1
            events.append(Closed())
            return
        try:
            cmd = decode_command(p)  # lenient, but guard anyway: never raise on input
        except ProtocolError:
            self.stats.ignored += 1
            return
        events.append(CommandReceived(cmd))
