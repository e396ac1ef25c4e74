"""Host->robot commands: numbers, argument encoding and decoding (docs/protocol.md §1.3-§3)."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum
from typing import Literal

from .framing import Packet, frame

INT_MAX = 32767  # §1.3: usable magnitude 0..32767
MAX_COUNTED_STR = 199  # §1.4 comStr / comStrN
MAX_RAW_DATA = 200  # §1.4 comDataN

StrForm = Literal["counted", "counted_nul", "raw"]


class ArgType(IntEnum):
    """Argument type byte (§1.3)."""

    INT = 0x3B
    NINT = 0x1B
    STR = 0x2B


class Command(IntEnum):
    """Every command number of §3.1 plus the MobileSim SIM_* of §7.2 (aliases share a value)."""

    PULSE = 0
    SYNC0 = 0
    OPEN = 1
    SYNC1 = 1
    CLOSE = 2
    SYNC2 = 2
    POLLING = 3
    ENABLE = 4
    SETA = 5
    SETV = 6
    SETO = 7
    MOVE = 8
    ROTATE = 9
    SETRV = 10
    VEL = 11
    HEAD = 12
    DHEAD = 13
    SAY = 15
    JOYINFO = 17
    JOYREQUEST = 17
    CONFIG = 18
    ENCODER = 19
    SETRVDIR = 20
    RVEL = 21
    DCHEAD = 22
    SETRA = 23
    IMUREQUEST = 26
    SEEKURIMU = 26
    SONAR = 28
    STOP = 29
    DIGOUT = 30
    TIMER = 31
    SETPBIOPORT = 31
    VEL2 = 32
    GRIPPER = 33
    ADSEL = 35
    GRIPPERVAL = 36
    GRIPPERPACREQUEST = 37
    GYROCALCW = 38
    GYROCALCCW = 39
    IOREQUEST = 40
    PTUPOS = 41
    TTY2 = 42
    GETAUX = 43
    BUMPSTALL = 44
    TCM2 = 45
    DOCK = 46
    JOYDRIVE = 47
    SONARCYCLE = 48
    MOVINGBLINK = 49
    HOSTBAUD = 50
    AUX1BAUD = 51
    AUX2BAUD = 52
    AUX3BAUD = 53
    ESTOP = 55
    ESTALL = 56
    QSTOP = 57
    GYRO = 58
    MESSAGE = 59
    TTY4 = 60
    GETAUX3 = 61
    BATTERYINFO = 62
    LOADWORLD = 63
    STEP = 64
    CALCOMP = 65
    TTY3 = 66
    GETAUX2 = 67
    CHARGE = 68
    SETSIMORIGINTH = 68
    RESETSIMTOORIGIN = 69
    ARM_INFO = 70
    ARM_STATUS = 71
    ARM_INIT = 72
    ARM_CHECK = 73
    ARM_POWER = 74
    ARM_HOME = 75
    ARM_PARK = 76
    ARM_POS = 77
    ARM_SPEED = 78
    ARM_STOP = 79
    ARM_AUTOPARK = 80
    ARM_GRIPPARK = 81
    ROTKP = 82
    ROTKV = 83
    ROTKI = 84
    TRANSKP = 85
    TRANSKV = 86
    TRANSKI = 87
    REVCOUNT = 88
    DRIFTFACTOR = 89
    SOUND = 90
    PLAYLIST = 91
    SOUNDTOG = 92
    TICKSMM = 93
    POWER_PC = 95
    POWER_LRF = 96
    POWER_5V = 97
    POWER_12V = 98
    POWER_24V = 98
    LATVEL = 110
    LATACCEL = 113
    RECENTERWHEELS = 120
    ACCELINFO = 123
    TORQUEINFO = 124
    POWER_AUX_PC = 125
    POWER_TOUCHSCREEN = 126
    POWER_PTZ = 127
    POWER_AUDIO = 128
    POWER_LRF2 = 129
    HEADINGINFO = 149
    ROTVEL_CLOSEDLOOP_ENABLE = 150
    SRECORD = 210
    MARCDEBUG = 211
    WHEEL_LIGHT = 212
    ABSOLUTE_MAXES = 213
    SAFETY_STATE_INFO = 214
    SAFETY_SET_STATE = 215
    SAFETY_DISABLE_POWER_OFF_TIMER = 216
    SAFETY_ZONE_ACTIVE = 217
    WHEELINFO_REQUEST = 218
    MARC_CONFIG_SET = 219
    MARC_CONFIG_GET = 220
    SIM_SET_POSE = 224
    SIM_RESET = 225
    SIM_MODEL_CONFIG = 226
    SIM_LRF_ENABLE = 230
    SIM_LRF_SET_FOV_START = 231
    SIM_LRF_SET_FOV_END = 232
    SIM_LRF_SET_RES = 233
    SIM_CTRL = 236
    SIM_STAT = 237
    SIM_MESSAGE = 238
    SIM_EXIT = 239
    BATTEST = 250
    DIGTEMPTEST = 251
    SPOOFANALOGTEMP = 252
    RESET = 253
    POWERONLIKE_RESET = 253
    MAINTENANCE = 255


# §2.6: HOSTBAUD argument -> host link rate (index = code); AUX*BAUD use the same codes
HOSTBAUD_RATES: tuple[int, ...] = (9600, 19200, 38400, 57600, 115200)


def _check_cmd(cmd: int) -> None:
    if not 0 <= int(cmd) <= 0xFF:
        raise ValueError(f"command number {cmd} outside 0..255")


def int_arg(value: int) -> bytes:
    """§1.3 sign/magnitude int argument: 3B|1B, magnitude LSB first; |value| <= 32767."""
    if isinstance(value, float) or not -INT_MAX <= value <= INT_MAX:
        raise ValueError(f"int argument {value!r} outside -32767..32767")
    mag = -value if value < 0 else value
    return bytes((ArgType.NINT if value < 0 else ArgType.INT, mag & 0xFF, mag >> 8))


def encode_command(
    cmd: int, arg: int | str | bytes | None = None, *, str_form: StrForm = "counted"
) -> bytes:
    """Framed command bytes. str_form: "counted" = comStrN (len + chars), "counted_nul" = comStr
    (len + chars + NUL), "raw" = comDataN (0x2B + bytes, no length) (§1.4)."""
    _check_cmd(cmd)
    head = bytes((int(cmd),))
    if arg is None:
        return frame(head)
    if isinstance(arg, int):
        return frame(head + int_arg(arg))
    if isinstance(arg, str):
        try:
            data = arg.encode("latin-1")
        except UnicodeEncodeError as e:
            raise ValueError(f"string argument {arg!r} is not latin-1") from e
    elif isinstance(arg, bytes | bytearray):
        data = bytes(arg)
    else:
        raise ValueError(f"unsupported argument {arg!r}")
    if str_form == "raw":
        if len(data) > MAX_RAW_DATA:
            raise ValueError(f"raw data of {len(data)} bytes exceeds {MAX_RAW_DATA}")
        return frame(head + bytes((ArgType.STR,)) + data)
    if str_form not in ("counted", "counted_nul"):
        raise ValueError(f"unknown str_form {str_form!r}")
    if len(data) > MAX_COUNTED_STR:
        raise ValueError(f"string of {len(data)} bytes exceeds {MAX_COUNTED_STR}")
    nul = b"\x00" if str_form == "counted_nul" else b""
    return frame(head + bytes((ArgType.STR, len(data))) + data + nul)


@dataclass(frozen=True)
class CommandPacket:
    """A decoded command. `value` is the signed int for INT/NINT arguments (MobileSim rule §1.3);
    `data` is the string bytes (STR) or any bytes after the int / an untyped payload."""

    command: int
    value: int | None
    data: bytes | None
    raw: Packet

    @property
    def name(self) -> str:
        try:
            return Command(self.command).name
        except ValueError:
            return f"CMD_{self.command}"


_RAW_STR_COMMANDS = frozenset({Command.SIM_CTRL})  # always sent with comDataN (§7.2)


def decode_command(p: Packet) -> CommandPacket:
    """Decode any command packet leniently (never raises): robot side of §1.3/§1.4."""
    pl = p.payload
    if not pl:
        return CommandPacket(p.id, None, None, p)
    t = pl[0]
    if t in (ArgType.INT, ArgType.NINT):
        if len(pl) < 3:  # e.g. p2os SETO "07 3B" (§9.1 #4)
            return CommandPacket(p.id, None, pl[1:] or None, p)
        (v,) = struct.unpack_from("<h", pl, 1)
        if t == ArgType.NINT:
            v = -v
        return CommandPacket(p.id, v, pl[3:] or None, p)
    if t == ArgType.STR:
        if p.id not in _RAW_STR_COMMANDS and len(pl) >= 2:
            n = pl[1]
            if len(pl) - 2 in (n, n + 1):  # counted, optional trailing NUL ignored (§1.4)
                return CommandPacket(p.id, None, pl[2 : 2 + n], p)
        return CommandPacket(p.id, None, pl[1:], p)
    return CommandPacket(p.id, None, pl, p)  # untyped payload, e.g. SIM_SET_POSE (§7.2)


def two_bytes_arg(high: int, low: int) -> int:
    """§1.3 "two-byte" argument: (high << 8) + low read as two's complement. Bytes may be given
    unsigned (0..255) or signed (-128..127); 0x8000 cannot be sent and raises ValueError."""
    for b in (high, low):
        if not -128 <= b <= 255:
            raise ValueError(f"byte value {b} outside -128..255")
    v = ((high & 0xFF) << 8) | (low & 0xFF)
    v = v - 0x10000 if v >= 0x8000 else v
    if v < -INT_MAX:
        raise ValueError("two-byte value 0x8000 is not representable (§1.3)")
    return v


def split_two_bytes(value: int) -> tuple[int, int]:
    """Inverse of two_bytes_arg: (high, low) as unsigned bytes."""
    v = value & 0xFFFF
    return v >> 8, v & 0xFF


def _s8(b: int) -> int:
    return b - 0x100 if b >= 0x80 else b


def vel2_arg(left_mm_s: float, right_mm_s: float, divisor: int = 20) -> int:
    """VEL2 argument (§3.2): high byte = left, low byte = right, each round(v / divisor) as a
    signed byte in -127..127 (no ARIA +128 clamp bug; beyond that raises ValueError)."""
    units = []
    for side, v in (("left", left_mm_s), ("right", right_mm_s)):
        u = round(v / divisor)
        if not -127 <= u <= 127:
            raise ValueError(f"VEL2 {side} {v} mm/s is {u} units, outside -127..127")
        units.append(u)
    return two_bytes_arg(units[0], units[1])


def split_vel2(value: int, divisor: int = 20) -> tuple[int, int]:
    """Robot-side VEL2 decode (§3.2, as MobileSim): (left_mm_s, right_mm_s)."""
    hi, lo = split_two_bytes(value)
    return _s8(hi) * divisor, _s8(lo) * divisor


def encode_sim_set_pose(x_mm: int, y_mm: int, th_deg: int) -> bytes:
    """SIM_SET_POSE (§7.2): 0x00 then s32 x, y, th (LE) as ArSimUtil sends it."""
    try:
        body = struct.pack("<Biii", 0, x_mm, y_mm, th_deg)
    except struct.error as e:
        raise ValueError(f"SIM_SET_POSE value out of range: {e}") from None
    return frame(bytes((Command.SIM_SET_POSE,)) + body)


def decode_sim_set_pose(cmd: CommandPacket) -> tuple[int, int, int] | None:
    """(x_mm, y_mm, th_deg) of a SIM_SET_POSE, None if the payload is too short."""
    pl = cmd.raw.payload
    if len(pl) < 13:
        return None
    x, y, th = struct.unpack_from("<iii", pl, 1)
    return x, y, th
