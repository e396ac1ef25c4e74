"""CONFIGpac, packet type 0x20, the reply to CONFIG (docs/protocol.md §5.1)."""

from __future__ import annotations

from dataclasses import dataclass, fields

from ._wire import Reader, pack, pack_str, size_of
from .errors import ProtocolError
from .framing import Packet

CONFIG_ID = 0x20


@dataclass(frozen=True)
class ConfigPacket:
    """All 67 fields of §5.1 in wire order, raw units. Trailing fields may be absent (None; ARIA
    reads them as 0); encode stops at the first None. Bytes after the last field go to `extra`."""

    robot_type: str | None = None  # str, Type (class), e.g. "Pioneer"
    subtype: str | None = None  # str, SubType, e.g. "p3dx-sh"
    serial_number: str | None = None  # str, MobileSim "SIM"
    unused: int | None = None  # u8, (was "AT with P2OS")
    rot_vel_top: int | None = None  # u16, deg/s
    trans_vel_top: int | None = None  # u16, mm/s
    rot_accel_top: int | None = None  # u16, deg/s^2
    trans_accel_top: int | None = None  # u16, mm/s^2
    pwm_max: int | None = None  # u16
    name: str | None = None  # str, robot name
    sip_cycle: int | None = None  # u8, ms
    host_baud: int | None = None  # u8, baud code
    aux1_baud: int | None = None  # u8
    has_gripper: int | None = None  # u16
    front_sonar: int | None = None  # u16
    rear_sonar: int | None = None  # u8, 1 byte (§5.1)
    low_battery: int | None = None  # u16, V x 10
    rev_count: int | None = None  # u16
    watchdog: int | None = None  # u16, ms
    normal_mpacs: int | None = None  # u8
    stall_val: int | None = None  # u16
    stall_count: int | None = None  # u16
    joy_vel: int | None = None  # u16, mm/s
    joy_rot_vel: int | None = None  # u16, deg/s
    rot_vel_max: int | None = None  # u16, deg/s, current
    trans_vel_max: int | None = None  # u16, mm/s, current
    rot_accel: int | None = None  # u16, deg/s^2
    rot_decel: int | None = None  # u16
    rot_kp: int | None = None  # u16
    rot_kv: int | None = None  # u16
    rot_ki: int | None = None  # u16
    trans_accel: int | None = None  # u16, mm/s^2
    trans_decel: int | None = None  # u16
    trans_kp: int | None = None  # u16
    trans_kv: int | None = None  # u16
    trans_ki: int | None = None  # u16
    front_bumps: int | None = None  # u8
    rear_bumps: int | None = None  # u8
    has_charger: int | None = None  # u8
    sonar_cycle: int | None = None  # u8, ms
    reset_baud: int | None = None  # u8, AUTOBAUD, 2 = may switch baud
    gyro_type: int | None = None  # u8
    drift_factor: int | None = None  # s16
    aux2_baud: int | None = None  # u8
    aux3_baud: int | None = None  # u8
    ticks_mm: int | None = None  # u16
    shutdown_voltage: int | None = None  # u16, V x 10
    firmware_version: str | None = None  # str
    gyro_cw: int | None = None  # u16
    gyro_ccw: int | None = None  # u16
    kinematics_delay: int | None = None  # u8, ms
    lat_vel_top: int | None = None  # u16
    lat_accel_top: int | None = None  # u16
    lat_vel_max: int | None = None  # u16
    lat_accel: int | None = None  # u16
    lat_decel: int | None = None  # u16
    powerbot_charge_threshold: int | None = None  # u16, the last MobileSim field
    pdb_port: int | None = None  # u8
    gyro_rate_limit: int | None = None  # u16
    high_temperature_shutdown: int | None = None  # s8
    power_bits: int | None = None  # u16
    battery_type: int | None = None  # u8
    state_of_charge_low: int | None = None  # u16
    state_of_charge_shutdown: int | None = None  # u16
    firmware_bootloader_version: str | None = None  # str
    config_flags: int | None = None  # u32
    gyro_fw_version: int | None = None  # s16
    extra: bytes = b""

    @classmethod
    def decode(cls, p: Packet) -> ConfigPacket:
        if p.id != CONFIG_ID:
            raise ProtocolError(f"packet id {p.id:#04x} is not a CONFIGpac")
        r = Reader(p.payload)
        values: dict[str, int | str] = {}
        for name, kind in _SPEC:
            if not r.remaining:
                break
            values[name] = r.read_str() if kind == "str" else r.read(kind)
        return cls(**values, extra=r.rest())  # type: ignore[arg-type]

    def to_packet(self) -> Packet:
        out: list[bytes] = []
        complete = True
        for name, kind in _SPEC:
            v = getattr(self, name)
            if v is None:
                complete = False
                break
            out.append(pack_str(v) if kind == "str" else pack(kind, v))
        if self.extra:
            if not complete:
                raise ProtocolError("CONFIGpac extra bytes need every field present")
            out.append(self.extra)
        return Packet(CONFIG_ID, b"".join(out))

    def to_bytes(self) -> bytes:
        return self.to_packet().to_bytes()


_SPEC: tuple[tuple[str, str], ...] = (
    ("robot_type", "str"),
    ("subtype", "str"),
    ("serial_number", "str"),
    ("unused", "u8"),
    ("rot_vel_top", "u16"),
    ("trans_vel_top", "u16"),
    ("rot_accel_top", "u16"),
    ("trans_accel_top", "u16"),
    ("pwm_max", "u16"),
    ("name", "str"),
    ("sip_cycle", "u8"),
    ("host_baud", "u8"),
    ("aux1_baud", "u8"),
    ("has_gripper", "u16"),
    ("front_sonar", "u16"),
    ("rear_sonar", "u8"),
    ("low_battery", "u16"),
    ("rev_count", "u16"),
    ("watchdog", "u16"),
    ("normal_mpacs", "u8"),
    ("stall_val", "u16"),
    ("stall_count", "u16"),
    ("joy_vel", "u16"),
    ("joy_rot_vel", "u16"),
    ("rot_vel_max", "u16"),
    ("trans_vel_max", "u16"),
    ("rot_accel", "u16"),
    ("rot_decel", "u16"),
    ("rot_kp", "u16"),
    ("rot_kv", "u16"),
    ("rot_ki", "u16"),
    ("trans_accel", "u16"),
    ("trans_decel", "u16"),
    ("trans_kp", "u16"),
    ("trans_kv", "u16"),
    ("trans_ki", "u16"),
    ("front_bumps", "u8"),
    ("rear_bumps", "u8"),
    ("has_charger", "u8"),
    ("sonar_cycle", "u8"),
    ("reset_baud", "u8"),
    ("gyro_type", "u8"),
    ("drift_factor", "s16"),
    ("aux2_baud", "u8"),
    ("aux3_baud", "u8"),
    ("ticks_mm", "u16"),
    ("shutdown_voltage", "u16"),
    ("firmware_version", "str"),
    ("gyro_cw", "u16"),
    ("gyro_ccw", "u16"),
    ("kinematics_delay", "u8"),
    ("lat_vel_top", "u16"),
    ("lat_accel_top", "u16"),
    ("lat_vel_max", "u16"),
    ("lat_accel", "u16"),
    ("lat_decel", "u16"),
    ("powerbot_charge_threshold", "u16"),
    ("pdb_port", "u8"),
    ("gyro_rate_limit", "u16"),
    ("high_temperature_shutdown", "s8"),
    ("power_bits", "u16"),
    ("battery_type", "u8"),
    ("state_of_charge_low", "u16"),
    ("state_of_charge_shutdown", "u16"),
    ("firmware_bootloader_version", "str"),
    ("config_flags", "u32"),
    ("gyro_fw_version", "s16"),
)
assert tuple(n for n, _ in _SPEC) == tuple(f.name for f in fields(ConfigPacket))[:-1]
assert all(k == "str" or size_of(k) for _, k in _SPEC)
