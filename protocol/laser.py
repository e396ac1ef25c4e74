"""Simulated-laser packets of MobileSim/AMRISim (0x60 plain, 0x61 extended), both directions.

A simulator sends one laser scan as a run of packets after each SIP, at most 32 readings each
(docs/laser.md). Layout after the packet ID, little-endian:

* 0x60 only: s16 x, s16 y, s16 th of the robot (mm, mm, deg; ARIA ignores them);
* u16 total readings in the whole scan, u16 index of the first reading in this packet,
  u8 number of readings in this packet;
* per reading: u16 range in mm; in 0x61 followed by u8 reflectance and two reserved bytes;
* 0x61 only: u8 laser device index, u8 flags (bit 0: the robot moved since the last scan).

ARIA's reader does not read the 0x61 trailer, so `decode` accepts a packet without it. The
reading angles are not in the packet: the client knows the field of view and increment it set
(SIM_LRF_* commands). Robot units (mm, raw indices) inside; `ranges_m` is the SI accessor.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

from .errors import ProtocolError
from .framing import Packet

LASER_ID = 0x60
LASER_EXT_ID = 0x61
LASER_IDS = frozenset({LASER_ID, LASER_EXT_ID})
MAX_READINGS_PER_PACKET = 32  # what MobileSim puts in one packet (keeps it under 200 bytes)
FLAG_MOVED = 0x01
# Where the laser sits on a Pioneer: LaserX 21 mm, LaserY 0, LaserTh 0 in ARIA's p3dx-sh.p
# (x forward, y left in m, heading rad): the emulator mounts it there, the daemon reports it.
DEFAULT_MOUNT = (0.021, 0.0, 0.0)
MAX_RANGE_MM = 32000  # LMS200 in its 32 m mode: a reading this long is "no echo"
MAX_RANGE = MAX_RANGE_MM / 1000.0  # m


@dataclass(frozen=True)
class LaserScan:
    """One whole scan as assembled from its packets: ranges in mm, reading 0 first."""

    ranges: tuple[int, ...]

    def ranges_m(self) -> tuple[float, ...]:
        """The ranges in metres (SI accessor)."""
        return tuple(r / 1000.0 for r in self.ranges)


# The one layout definition, used by decode and encode.
_POSE = struct.Struct("<hhh")  # 0x60 only
_HEAD = struct.Struct("<HHB")  # total, first, count
_READING = {LASER_ID: struct.Struct("<H"), LASER_EXT_ID: struct.Struct("<HBBB")}
_TRAILER = struct.Struct("<BB")  # 0x61 only: device index, flags


@dataclass(frozen=True)
class LaserPacket:
    """One laser packet: readings `first .. first + len(ranges) - 1` of a `total`-reading scan."""

    total: int
    first: int
    ranges: tuple[int, ...]  # mm
    reflectance: tuple[int, ...] = ()  # 0x61: one per reading (0 = none); 0x60: empty
    extended: bool = True
    device: int = 0  # 0x61 trailer
    flags: int = 0  # 0x61 trailer, FLAG_MOVED
    pose: tuple[int, int, int] = (0, 0, 0)  # 0x60 only: robot x, y mm, th deg

    @property
    def packet_id(self) -> int:
        return LASER_EXT_ID if self.extended else LASER_ID

    def ranges_m(self) -> tuple[float, ...]:
        """The ranges in metres (SI accessor)."""
        return tuple(r / 1000.0 for r in self.ranges)

    @classmethod
    def decode(cls, p: Packet) -> LaserPacket:
        if p.id not in LASER_IDS:
            raise ProtocolError(f"packet id {p.id:#04x} is not a laser packet (0x60/0x61)")
        ext = p.id == LASER_EXT_ID
        pl = p.payload
        pos = 0
        pose = (0, 0, 0)
        try:
            if not ext:
                pose = _POSE.unpack_from(pl, 0)
                pos = _POSE.size
            total, first, count = _HEAD.unpack_from(pl, pos)
        except struct.error:
            raise ProtocolError(f"laser packet of {len(pl)} bytes: truncated header") from None
        pos += _HEAD.size
        rd = _READING[p.id]
        need = pos + count * rd.size
        if len(pl) < need:
            raise ProtocolError(f"laser packet says {count} readings but has {len(pl)} bytes")
        if first + count > total:
            raise ProtocolError(f"laser readings {first}..{first + count - 1} beyond total {total}")
        vals = [rd.unpack_from(pl, pos + i * rd.size) for i in range(count)]
        ranges = tuple(v[0] for v in vals)
        refl = tuple(v[1] for v in vals) if ext else ()
        device = flags = 0
        rest = len(pl) - need
        if ext and rest == _TRAILER.size:
            device, flags = _TRAILER.unpack_from(pl, need)
        elif rest:
            raise ProtocolError(f"laser packet has {rest} unexpected trailing bytes")
        return cls(total, first, ranges, refl, ext, device, flags, pose)

    def to_packet(self) -> Packet:
        n = len(self.ranges)
        if self.extended and len(self.reflectance) not in (0, n):
            raise ProtocolError("reflectance must be empty or one per reading")
        if n > 255 or self.first + n > self.total:
            raise ProtocolError(f"{n} readings from {self.first} do not fit total {self.total}")
        out = bytearray()
        try:
            if not self.extended:
                out += _POSE.pack(*self.pose)
            out += _HEAD.pack(self.total, self.first, n)
            if self.extended:
                refl = self.reflectance or (0,) * n
                rd = _READING[LASER_EXT_ID]
                for r, f in zip(self.ranges, refl, strict=True):
                    out += rd.pack(r, f, 0, 0)
                out += _TRAILER.pack(self.device, self.flags)
            else:
                out += struct.pack(f"<{n}H", *self.ranges)
        except struct.error as e:
            raise ProtocolError(f"laser field out of range: {e}") from None
        return Packet(self.packet_id, bytes(out))

    def to_bytes(self) -> bytes:
        return self.to_packet().to_bytes()


def encode_scan(
    ranges_mm: list[int] | tuple[int, ...],
    *,
    extended: bool = True,
    device: int = 0,
    moved: bool = False,
    pose: tuple[int, int, int] = (0, 0, 0),
    per_packet: int = MAX_READINGS_PER_PACKET,
) -> list[bytes]:
    """One whole scan as framed packets of at most `per_packet` readings (MobileSim's split).
    The "moved" flag goes into the first packet only, as MobileSim clears it once sent."""
    total = len(ranges_mm)
    out = []
    for first in range(0, total, per_packet):
        chunk = tuple(ranges_mm[first : first + per_packet])
        flags = FLAG_MOVED if moved and first == 0 else 0
        out.append(LaserPacket(total, first, chunk, (), extended, device, flags, pose).to_bytes())
    return out


@dataclass
class LaserScanAssembler:
    """Sans-I/O: joins the packets of a scan; `feed` returns the whole scan (mm) once complete.

    A packet that does not continue the scan being built (wrong index or total) restarts the
    assembly from it; an incomplete scan is dropped and counted in `dropped`."""

    scans: int = 0
    dropped: int = 0
    _total: int = -1
    _buf: list[int] = field(default_factory=list)

    def feed(self, pk: LaserPacket) -> LaserScan | None:
        if pk.first == 0 or pk.total != self._total or pk.first != len(self._buf):
            if self._buf:
                self.dropped += 1
            self._buf = []
            self._total = pk.total
            if pk.first != 0:  # joined in the middle of a scan: wait for the next one
                return None
        self._buf.extend(pk.ranges)
        if len(self._buf) >= self._total:
            scan = LaserScan(tuple(self._buf[: self._total]))
            self._buf = []
            self.scans += 1
            return scan
        return None

    def reset(self) -> None:
        self._buf = []
        self._total = -1
