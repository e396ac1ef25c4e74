"""§8.3/§8.4 synthetic SIPs, tail groups (§4.1), CONFIGpac/SYNC2/ENCODER/SIMSTAT codecs."""

from __future__ import annotations

import math
from typing import Any

import pytest

from protocol import (
    ConfigPacket,
    EncoderPacket,
    Packet,
    ProtocolError,
    SimStat,
    Sip,
    SipInterpreter,
    SonarReading,
    SyncReply,
    params_for,
)

from .conftest import h

SIP_A = h(
    "FA FB 28 32 E8 03 F4 01 00 04 64 00 78 00 7D 00 00 00 04 1F 00 00 02 00 F4 01 07 D2 04"
    " 00 00 00 FF 00 7D 00 00 73 00 00 00 A4 B6"
)
SIP_B = h(
    "FA FB 1B 33 FF 7F 02 00 00 F8 38 FF C8 00 78 01 01 00 00 01 00 00 00 00 00 00 00 00 AD 7A"
)
SYNC2_MS = h(
    "FA FB 1A 02 4D 6F 62 69 6C 65 53 69 6D 00 50 69 6F 6E 65 65 72 00 70 33 64 78 00 93 45"
)


def test_sip_a_raw_fields() -> None:
    p = Packet.from_bytes(SIP_A)
    assert p.id == 0x32 and SIP_A[2] == 40
    s = Sip.decode(p)
    assert (s.x, s.y, s.th, s.left_vel, s.right_vel) == (1000, 500, 1024, 100, 120)
    assert (s.battery, s.stall_bumpers, s.control, s.flags, s.compass) == (125, 0, 1024, 0x1F, 0)
    assert s.sonar == (SonarReading(0, 500), SonarReading(7, 1234))
    assert (s.grip_state, s.anport, s.analog, s.digin, s.digout) == (0, 0, 0, 0xFF, 0)
    assert (s.battery_x10, s.charge_state, s.rot_vel, s.fault_flags) == (125, 0, 115, 0)
    assert s.lat_vel is None and s.temperature is None and s.flags3 is None
    assert s.tail_fields[-1] == "fault_flags"
    assert s.to_bytes() == SIP_A


def test_sip_a_si_values() -> None:
    st = SipInterpreter(params_for("p3dx-sh")).update(Sip.decode(Packet.from_bytes(SIP_A)))
    assert st.x == pytest.approx(1.0) and st.y == pytest.approx(0.5)
    assert math.degrees(st.theta) == pytest.approx(90.0, abs=0.01)
    assert (st.left_vel, st.right_vel, st.v) == pytest.approx((0.1, 0.12, 0.11))
    assert st.w == pytest.approx(math.radians(11.5))
    assert st.battery_v == pytest.approx(12.5)
    assert st.motors_enabled and st.sonar_enabled and not st.estop
    assert not (st.stall_left or st.stall_right) and st.bumpers_front == st.bumpers_rear == 0
    assert st.sonar == pytest.approx({0: 0.5, 7: 1.234})
    assert st.moving


def test_sip_b_raw_and_si() -> None:
    s = Sip.decode(Packet.from_bytes(SIP_B))
    assert s.packet_id == 0x33 and SIP_B[2] == 27
    assert (s.x, s.y, s.th, s.left_vel, s.right_vel) == (0x7FFF, 2, -2048, -200, 200)
    assert (s.battery, s.stall_bumpers, s.control, s.flags, s.compass) == (120, 0x0101, 0, 1, 0)
    assert s.sonar == ()
    assert (s.grip_state, s.anport, s.analog, s.digin, s.digout) == (0, 0, 0, 0, 0)
    assert s.battery_x10 is None and s.rot_vel is None
    assert s.to_bytes() == SIP_B
    st = SipInterpreter(params_for("p3dx-sh")).update(s)
    assert abs(abs(st.theta) - math.pi) < 1e-3 and -math.pi < st.theta <= math.pi
    assert st.stall_left and st.stall_right
    assert st.battery_v == pytest.approx(12.0)
    assert st.v == 0.0 and st.w == pytest.approx(200 * 0.0056)  # (R - L)/2 x DiffConv
    assert st.motors_enabled and not st.sonar_enabled and st.moving
    assert st.x == pytest.approx(-0.001)  # first counter read as signed 15-bit


def test_bumper_and_flag_bits() -> None:
    # low byte 0x06: rear segments 0, 1; high byte 0xA1: right stall + front segments 4, 6
    s = Sip(stall_bumpers=0xA106, flags=0x0021)
    st = SipInterpreter(params_for("p3dx")).update(s)
    assert st.bumpers_rear == 0b011 and st.bumpers_front == 0b101_0000
    assert st.stall_right and not st.stall_left and st.estop and st.motors_enabled
    assert not st.sonar_enabled and not st.moving


@pytest.mark.parametrize("keep", [3, 6, 11])  # inside [grip..digout], [battx10], [faultflags]
def test_sip_tail_groups_are_never_split(keep: int) -> None:
    payload = Packet.from_bytes(SIP_A).payload
    tail_start = len(payload) - 12  # SIP A tail: 5 + 2 + 1 + 2 + 2 bytes
    with pytest.raises(ProtocolError, match="split"):
        Sip.decode(Packet(0x32, payload[: tail_start + keep]))


def test_sip_encode_stops_at_first_absent_group() -> None:
    io: dict[str, Any] = {"grip_state": 0, "anport": 0, "analog": 0, "digin": 1, "digout": 0}
    with_gap = Sip(**io, charge_state=3)  # battery_x10 absent -> charge_state not sent
    assert with_gap.to_packet().payload == Sip(**io).to_packet().payload
    assert len(Sip(**io).to_packet().payload) == 19 + 5
    assert len(Sip(grip_state=0).to_packet().payload) == 19  # partial I/O group = absent
    with pytest.raises(ProtocolError):
        Sip.decode(Packet(0x32, SIP_A[4:20]))
    with pytest.raises(ProtocolError):  # claims 2 readings, has none
        Sip.decode(Packet(0x32, bytes(18) + b"\x02"))
    with pytest.raises(ProtocolError, match="not a SIP"):
        Sip.decode(Packet(0x20, b""))
    with pytest.raises(ProtocolError):
        Sip(x=70000).to_packet()


def test_sip_extra_bytes_after_flags3_kept() -> None:
    s = Sip(
        grip_state=0, anport=0, analog=0, digin=0, digout=0, battery_x10=130, charge_state=0,
        rot_vel=0, fault_flags=0, lat_vel=0, temperature=-127, state_of_charge=50, uc_time=7,
        flags3=1, extra=b"\x01\x02",
    )  # fmt: skip
    assert Sip.decode(s.to_packet()) == s
    with pytest.raises(ProtocolError):
        Sip(extra=b"\x00").to_packet()


def test_sync_reply_vector() -> None:
    r = SyncReply.decode(Packet.from_bytes(SYNC2_MS))
    assert r == SyncReply("MobileSim", "Pioneer", "p3dx")
    assert r.to_bytes() == SYNC2_MS
    with pytest.raises(ProtocolError):
        SyncReply.decode(Packet(2, b"a\x00b\x00c"))
    with pytest.raises(ProtocolError):
        SyncReply.decode(Packet(2, b"a\x00b\x00c\x00d"))
    with pytest.raises(ProtocolError):
        SyncReply("a\x00", "b", "c").to_packet()


def test_encoder_packet() -> None:
    e = EncoderPacket(-5, 1 << 30)
    assert EncoderPacket.decode(e.to_packet()) == e
    assert e.to_packet().payload == bytes.fromhex("fbffffff00000040")
    with pytest.raises(ProtocolError):
        EncoderPacket.decode(Packet(0x90, b"\x00" * 7))
    with pytest.raises(ProtocolError):
        EncoderPacket(1 << 31, 0).to_packet()


def test_simstat_layout_and_optional_blocks() -> None:
    s = SimStat(flags=4, x=1000, y=-2000, z=0, th=90, odom_err_x=123)
    p = s.to_packet()
    assert p.id == 0x62 and p.payload[:2] == b"\x00\x00" and len(p.payload) == 2 + 26 + 16 + 12
    assert SimStat.decode(p) == s
    short = SimStat(x=1, lat=None, lon=None, alt=None, dop=None, odom_err_x=None,
                    odom_err_y=None, odom_err_th=None)  # fmt: skip
    assert len(short.to_packet().payload) == 28
    assert SimStat.decode(short.to_packet()) == short
    with pytest.raises(ProtocolError):
        SimStat.decode(Packet(0x62, p.payload[:-1]))
    with pytest.raises(ProtocolError):
        SimStat.decode(Packet(0x62, p.payload[:20]))


def test_config_trailing_fields_optional() -> None:
    c = ConfigPacket(robot_type="Pioneer", subtype="p3dx-sh", serial_number="SIM", unused=0)
    p = c.to_packet()
    assert p.payload == b"Pioneer\x00p3dx-sh\x00SIM\x00\x00"
    back = ConfigPacket.decode(p)
    assert back == c and back.rot_vel_top is None
    # a gap stops the encoding
    assert ConfigPacket(robot_type="P", unused=1).to_packet().payload == b"P\x00"
    with pytest.raises(ProtocolError):
        ConfigPacket.decode(Packet(0x20, b"Pioneer\x00p3dx\x00SIM\x00\x00\x0f"))  # split u16
    with pytest.raises(ProtocolError):
        ConfigPacket(robot_type="P", subtype="x", serial_number="s", unused=300).to_packet()
