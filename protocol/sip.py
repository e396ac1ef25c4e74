"""Standard SIP, packet types 0x32/0x33, in raw robot units (docs/protocol.md §4.1)."""

from __future__ import annotations

import struct
from dataclasses import dataclass, fields
from typing import NamedTuple

from .errors import ProtocolError
from .framing import Packet

SIP_STOPPED = 0x32
SIP_MOVING = 0x33
SIP_IDS = frozenset({SIP_STOPPED, SIP_MOVING})  # AC accepts only these two (§2.5, §9.1 #7)

# type, XPOS, YPOS, THPOS, L VEL, R VEL, BATTERY, STALL+BUMPERS, CONTROL, FLAGS, COMPASS, count
_HEAD = struct.Struct("<BHHhhhBHhHBB")


class SonarReading(NamedTuple):
    number: int  # disc 0..31
    range: int  # raw units, x RangeConvFactor -> mm


# §4.1: optional tail groups, each read only if bytes remain; a group is never split.
_GROUPS: tuple[tuple[tuple[str, ...], str], ...] = (
    (("grip_state", "anport", "analog", "digin", "digout"), "BBBBB"),
    (("battery_x10",), "H"),
    (("charge_state",), "B"),
    (("rot_vel",), "h"),  # deg/s x 10
    (("fault_flags",), "H"),
    (("lat_vel",), "h"),
    (("temperature",), "b"),  # degC, MobileSim -127 = none
    (("state_of_charge",), "b"),  # percent
    (("uc_time",), "I"),  # us (MTX)
    (("flags3",), "I"),  # MTX
)


def _tail_layouts() -> list[tuple[tuple[str, ...], struct.Struct]]:
    """Layout k = the first k groups as one struct (k = 0..10)."""
    out = []
    for k in range(len(_GROUPS) + 1):
        names = tuple(n for g in _GROUPS[:k] for n in g[0])
        out.append((names, struct.Struct("<" + "".join(g[1] for g in _GROUPS[:k]))))
    return out


_TAILS = _tail_layouts()
_TAIL_BY_SIZE = {st.size: (names, st) for names, st in _TAILS}
_FULL_TAIL = _TAILS[-1][1].size
_TAIL_NAMES = _TAILS[-1][0]
_TAILS_BY_FIELDS = {len(names): st for names, st in _TAILS}
_READINGS = [struct.Struct("<" + "BH" * n) for n in range(256)]


@dataclass(frozen=True)
class Sip:
    """One standard SIP. Raw units; tail fields are None when the robot did not send them."""

    packet_id: int = SIP_STOPPED  # 0x32 stopped / 0x33 moving
    x: int = 0  # u16 wrapping counter (15 bits on ARCOS, 16 on MobileSim)
    y: int = 0
    th: int = 0  # s16 angle units
    left_vel: int = 0  # s16 x VelConvFactor -> mm/s
    right_vel: int = 0
    battery: int = 0  # u8 tenths of a volt
    stall_bumpers: int = 0  # bit0 L stall, 1-7 rear bumpers, bit8 R stall, 9-15 front
    control: int = 0  # s16 heading setpoint, angle units
    flags: int = 0  # bit0 motors, 1-4 sonar arrays, 5 e-stop, 10 charger power good
    compass: int = 0  # 2-degree units
    sonar: tuple[SonarReading, ...] = ()
    grip_state: int | None = None
    anport: int | None = None
    analog: int | None = None
    digin: int | None = None
    digout: int | None = None
    battery_x10: int | None = None
    charge_state: int | None = None
    rot_vel: int | None = None
    fault_flags: int | None = None
    lat_vel: int | None = None
    temperature: int | None = None
    state_of_charge: int | None = None
    uc_time: int | None = None
    flags3: int | None = None
    extra: bytes = b""  # bytes after FLAGS3 (unknown newer fields), kept for re-encoding

    @classmethod
    def decode(cls, p: Packet) -> Sip:
        if p.id not in SIP_IDS:
            raise ProtocolError(f"packet id {p.id:#04x} is not a SIP")
        data = bytes((p.id,)) + p.payload
        size = len(data)
        if size < _HEAD.size:
            raise ProtocolError(f"SIP of {size} bytes is shorter than {_HEAD.size}")
        pid, x, y, th, lv, rv, batt, sb, ctl, flags, compass, n = _HEAD.unpack_from(data)
        pos = _HEAD.size + 3 * n
        if pos > size:
            raise ProtocolError(f"SIP claims {n} sonar readings but has {size - _HEAD.size} bytes")
        flat = _READINGS[n].unpack_from(data, _HEAD.size)
        sonar = tuple(map(SonarReading, flat[0::2], flat[1::2]))
        left = size - pos
        layout = _TAIL_BY_SIZE.get(left)
        extra = b""
        if layout is None:
            if left < _FULL_TAIL:  # ends inside a group
                for names, st in _TAILS:
                    if st.size > left:
                        raise ProtocolError(f"SIP tail group {names[-1]} split")
            layout = _TAILS[-1]
            extra = data[pos + _FULL_TAIL :]
        names, st = layout
        tail = dict(zip(names, st.unpack_from(data, pos), strict=True))
        return cls(pid, x, y, th, lv, rv, batt, sb, ctl, flags, compass, sonar, **tail, extra=extra)

    def to_packet(self) -> Packet:
        values = [getattr(self, name) for name in _TAIL_NAMES]
        k = 0  # §4.1: stop at the first absent group
        for names, _ in _GROUPS:
            if any(v is None for v in values[k : k + len(names)]):
                break
            k += len(names)
        n = len(self.sonar)
        try:
            data = b"".join(
                (
                    _HEAD.pack(
                        self.packet_id,
                        self.x,
                        self.y,
                        self.th,
                        self.left_vel,
                        self.right_vel,
                        self.battery,
                        self.stall_bumpers,
                        self.control,
                        self.flags,
                        self.compass,
                        n,
                    ),
                    _READINGS[n].pack(*(v for r in self.sonar for v in r)),
                    _TAILS_BY_FIELDS[k].pack(*values[:k]),
                )
            )
        except (struct.error, IndexError) as e:
            raise ProtocolError(f"SIP field out of range: {e}") from None
        if self.extra:
            if k < len(_TAIL_NAMES):
                raise ProtocolError("SIP extra bytes need every tail group present")
            data += self.extra
        return Packet(data[0], data[1:])

    def to_bytes(self) -> bytes:
        return self.to_packet().to_bytes()

    @property
    def tail_fields(self) -> tuple[str, ...]:
        """Names of the tail fields present, in wire order."""
        return tuple(f.name for f in fields(self)[12:-1] if getattr(self, f.name) is not None)
