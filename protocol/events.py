"""Events produced by ClientConnection (h11 style)."""

from __future__ import annotations

from dataclasses import dataclass

from .config import ConfigPacket
from .framing import Packet
from .packets import EncoderPacket, SimStat, SyncReply
from .sip import Sip


@dataclass(frozen=True)
class Connected:
    """Handshake complete; OPEN, ENABLE, SONAR and CONFIG are already queued."""

    identity: SyncReply


@dataclass(frozen=True)
class SipReceived:
    sip: Sip


@dataclass(frozen=True)
class ConfigReceived:
    cfg: ConfigPacket


@dataclass(frozen=True)
class EncoderReceived:
    enc: EncoderPacket


@dataclass(frozen=True)
class SimStatReceived:
    stat: SimStat


@dataclass(frozen=True)
class OtherPacket:
    """Any other packet after Connected (also an undecodable SIP/CONFIG/...; see `error`)."""

    packet: Packet
    error: str | None = None


@dataclass(frozen=True)
class RobotWasOpen:
    """SIPs arrived during the handshake: the robot was still open, CLOSE was sent (§2.2)."""


@dataclass(frozen=True)
class HandshakeFailed:
    reason: str


Event = (
    Connected
    | SipReceived
    | ConfigReceived
    | EncoderReceived
    | SimStatReceived
    | OtherPacket
    | RobotWasOpen
    | HandshakeFailed
)
