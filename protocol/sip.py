"""Standard SIP, packet types 0x32/0x33, in raw robot units (fact sheet §4.1)."""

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
_READING = struct.Struct("<BH")


class SonarReading(NamedTuple):
    number: int  # disc 0..31
    range: int  # raw units, x RangeConvFactor -> mm


# §4.1: optional tail groups, each read only if bytes remain; a group is never split.
_GROUPS: tuple[tuple[tuple[str, ...], struct.Struct], ...] = (
    (("grip_state", "anport", "analog", "digin", "digout"), struct.Struct("<BBBBB")),
    (("battery_x10",), struct.Struct("<H")),
    (("charge_state",), struct.Struct("<B")),
    (("rot_vel",), struct.Struct("<h")),  # deg/s x 10
    (("fault_flags",), struct.Struct("<H")),
    (("lat_vel",), struct.Struct("<h")),
    (("temperature",), struct.Struct("<b")),  # degC, MobileSim -127 = none
    (("state_of_charge",), struct.Struct("<b")),  # percent
    (("uc_time",), struct.Struct("<I")),  # us (MTX)
    (("flags3",), struct.Struct("<I")),  # MTX
)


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
        if len(data) < _HEAD.size:
            raise ProtocolError(f"SIP of {len(data)} bytes is shorter than {_HEAD.size}")
        pid, x, y, th, lv, rv, batt, sb, ctl, flags, compass, n = _HEAD.unpack_from(data)
        pos = _HEAD.size
        end = pos + 3 * n
        if end > len(data):
            raise ProtocolError(f"SIP claims {n} sonar readings but has {len(data) - pos} bytes")
        sonar = tuple(SonarReading(*_READING.unpack_from(data, pos + 3 * k)) for k in range(n))
        tail: dict[str, int] = {}
        pos = end
        for names, st in _GROUPS:
            left = len(data) - pos
            if left == 0:
                break
            if left < st.size:
                raise ProtocolError(f"SIP tail group {names[0]} split ({left} of {st.size} bytes)")
            tail.update(zip(names, st.unpack_from(data, pos), strict=True))
            pos += st.size
        return cls(
            pid, x, y, th, lv, rv, batt, sb, ctl, flags, compass, sonar, **tail, extra=data[pos:]
        )

    def to_packet(self) -> Packet:
        try:
            out = [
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
                    len(self.sonar),
                )
            ]
            out.extend(_READING.pack(r[0], r[1]) for r in self.sonar)
            complete = True
            for names, st in _GROUPS:  # §4.1: stop at the first absent group
                values = [getattr(self, name) for name in names]
                if any(v is None for v in values):
                    complete = False
                    break
                out.append(st.pack(*values))
        except struct.error as e:
            raise ProtocolError(f"SIP field out of range: {e}") from None
        if self.extra:
            if not complete:
                raise ProtocolError("SIP extra bytes need every tail group present")
            out.append(self.extra)
        data = b"".join(out)
        return Packet(data[0], data[1:])

    def to_bytes(self) -> bytes:
        return self.to_packet().to_bytes()

    @property
    def tail_fields(self) -> tuple[str, ...]:
        """Names of the tail fields present, in wire order."""
        return tuple(f.name for f in fields(self)[12:-1] if getattr(self, f.name) is not None)
