"""Small robot->host packets: SYNC2 reply, ENCODERpac 0x90, SIMSTAT 0x62 (docs/protocol.md §2.1,
§5.2, §7.3)."""

from __future__ import annotations

import struct
from dataclasses import dataclass

from ._wire import Reader, pack_str
from .errors import ProtocolError
from .framing import Packet

SYNC2_ID = 2
ENCODER_ID = 0x90
SIMSTAT_ID = 0x62
RESET_IDS = frozenset({0xFE, 0xFF})  # microcontroller reset notice (§2.1 notes)


def _expect(p: Packet, pid: int, what: str) -> None:
    if p.id != pid:
        raise ProtocolError(f"packet id {p.id:#04x} is not {what} ({pid:#04x})")


@dataclass(frozen=True)
class SyncReply:
    """SYNC2 reply (§2.1 step 3): three NUL-terminated strings."""

    name: str
    robot_class: str
    subclass: str

    @classmethod
    def decode(cls, p: Packet) -> SyncReply:
        _expect(p, SYNC2_ID, "a SYNC2 reply")
        r = Reader(p.payload)
        name, robot_class, subclass = r.read_str(), r.read_str(), r.read_str()
        if r.remaining:
            raise ProtocolError(f"SYNC2 reply has {r.remaining} bytes after the three strings")
        return cls(name, robot_class, subclass)

    def to_packet(self) -> Packet:
        payload = pack_str(self.name) + pack_str(self.robot_class) + pack_str(self.subclass)
        return Packet(SYNC2_ID, payload)

    def to_bytes(self) -> bytes:
        return self.to_packet().to_bytes()


_ENC = struct.Struct("<ii")


@dataclass(frozen=True)
class EncoderPacket:
    """ENCODERpac 0x90 (§5.2): raw s32 left and right encoder counts."""

    left: int
    right: int

    @classmethod
    def decode(cls, p: Packet) -> EncoderPacket:
        _expect(p, ENCODER_ID, "an ENCODERpac")
        if len(p.payload) != _ENC.size:
            raise ProtocolError(f"ENCODERpac payload of {len(p.payload)} bytes, expected 8")
        left, right = _ENC.unpack(p.payload)
        return cls(left, right)

    def to_packet(self) -> Packet:
        try:
            return Packet(ENCODER_ID, _ENC.pack(self.left, self.right))
        except struct.error as e:
            raise ProtocolError(f"encoder count out of range: {e}") from None

    def to_bytes(self) -> bytes:
        return self.to_packet().to_bytes()


_SIMSTAT_HEAD = struct.Struct("<IHHHiiii")  # flags, 3 intervals, true x, y, z, th
_SIMSTAT_GPS = struct.Struct("<iiii")  # lat, lon (x 1e7), alt, DOP (x 100)
_SIMSTAT_ODOM = struct.Struct("<iii")  # odometry error x, y, th (x 1e7)


@dataclass(frozen=True)
class SimStat:
    """SIMSTAT 0x62 as MobileSim writes it (§7.3). True pose raw in mm and degrees.

    The GPS and odometry-error blocks are None when the packet ends before them (encode stops at
    the first absent block). MS always writes both, including the DOP word ARIA skips (§9.2)."""

    flags: int = 0  # bit 1 georeferenced map, bit 2 odometry-error info present
    sim_interval: int = 100  # ms
    real_interval: int = 100
    last_interval: int = 100
    x: int = 0  # true pose, mm
    y: int = 0
    z: int = 0
    th: int = 0  # deg
    lat: int | None = 0  # x 1e7
    lon: int | None = 0
    alt: int | None = 0  # x 100
    dop: int | None = -1  # x 100, -1 without georeference
    odom_err_x: int | None = 0  # x 1e7
    odom_err_y: int | None = 0
    odom_err_th: int | None = 0
    str1: str = ""  # the two leading (empty) strings
    str2: str = ""

    @classmethod
    def decode(cls, p: Packet) -> SimStat:
        _expect(p, SIMSTAT_ID, "a SIMSTAT")
        r = Reader(p.payload)
        str1, str2 = r.read_str(), r.read_str()
        if r.remaining < _SIMSTAT_HEAD.size:
            raise ProtocolError("SIMSTAT truncated before the true pose")
        head = _SIMSTAT_HEAD.unpack_from(r.data, r.pos)
        r.pos += _SIMSTAT_HEAD.size
        gps: tuple[int | None, ...] = (None,) * 4
        odom: tuple[int | None, ...] = (None,) * 3
        if r.remaining:
            if r.remaining < _SIMSTAT_GPS.size:
                raise ProtocolError("SIMSTAT GPS block split")
            gps = _SIMSTAT_GPS.unpack_from(r.data, r.pos)
            r.pos += _SIMSTAT_GPS.size
        if r.remaining:
            if r.remaining != _SIMSTAT_ODOM.size:
                raise ProtocolError(f"SIMSTAT odometry-error block of {r.remaining} bytes")
            odom = _SIMSTAT_ODOM.unpack_from(r.data, r.pos)
        flags, si, ri, li, x, y, z, th = head
        return cls(
            flags, si, ri, li, x, y, z, th,
            lat=gps[0], lon=gps[1], alt=gps[2], dop=gps[3],
            odom_err_x=odom[0], odom_err_y=odom[1], odom_err_th=odom[2],
            str1=str1, str2=str2,
        )  # fmt: skip

    def to_packet(self) -> Packet:
        out = [pack_str(self.str1), pack_str(self.str2)]
        try:
            out.append(
                _SIMSTAT_HEAD.pack(
                    self.flags,
                    self.sim_interval,
                    self.real_interval,
                    self.last_interval,
                    self.x,
                    self.y,
                    self.z,
                    self.th,
                )
            )
            gps = (self.lat, self.lon, self.alt, self.dop)
            odom = (self.odom_err_x, self.odom_err_y, self.odom_err_th)
            if None not in gps:
                out.append(_SIMSTAT_GPS.pack(*gps))
                if None not in odom:
                    out.append(_SIMSTAT_ODOM.pack(*odom))
        except struct.error as e:
            raise ProtocolError(f"SIMSTAT field out of range: {e}") from None
        return Packet(SIMSTAT_ID, b"".join(out))

    def to_bytes(self) -> bytes:
        return self.to_packet().to_bytes()
