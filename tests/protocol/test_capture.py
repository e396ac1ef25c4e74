"""The real ARIA <-> AMRISim capture: every packet parses, makes sense and re-encodes exactly."""

from __future__ import annotations

import math

import pytest

from protocol import (
    ClientConnection,
    ClientState,
    Command,
    ConfigPacket,
    ConfigReceived,
    Connected,
    Packet,
    SipInterpreter,
    SipReceived,
    StreamDecoder,
    SyncReply,
    decode_command,
    encode_command,
    params_for,
)
from protocol.session import choose_params
from protocol.sip import Sip

from .conftest import CapturedPacket


def robot_packets(capture: list[CapturedPacket]) -> list[Packet]:
    return [Packet.from_bytes(c.data) for c in capture if c.direction == "R>C"]


def test_every_packet_has_valid_frame_and_checksum(capture: list[CapturedPacket]) -> None:
    assert len(capture) == 77
    for c in capture:
        assert Packet.from_bytes(c.data).to_bytes() == c.data  # raises on a bad checksum


def test_stream_decoder_recovers_whole_capture(capture: list[CapturedPacket]) -> None:
    stream = b"".join(c.data for c in capture)
    for chunk in (1, 7, 64, 4096):
        d = StreamDecoder()
        got = []
        for i in range(0, len(stream), chunk):
            got += d.feed(stream[i : i + chunk])
        assert [p.to_bytes() for p in got] == [c.data for c in capture]
        assert d.stats.packets == 77 and d.stats.junk_bytes == 0 and d.buffered == 0


def test_identity_and_config(capture: list[CapturedPacket]) -> None:
    pk = robot_packets(capture)
    assert pk[0] == Packet(0) and pk[1] == Packet(1)
    ident = SyncReply.decode(pk[2])
    assert ident == SyncReply("AMRISim", "Pioneer", "p3dx-sh")
    assert ident.to_packet() == pk[2]
    (cfg_pkt,) = [p for p in pk if p.id == 0x20]
    cfg = ConfigPacket.decode(cfg_pkt)
    assert (cfg.robot_type, cfg.subtype, cfg.serial_number, cfg.name) == (
        "Pioneer",
        "p3dx-sh",
        "SIM",
        "AMRISim",
    )
    assert (cfg.rot_vel_top, cfg.trans_vel_top, cfg.rot_accel_top, cfg.trans_accel_top) == (
        9999,
        9999,
        9999,
        9999,
    )
    assert (cfg.pwm_max, cfg.sip_cycle, cfg.watchdog, cfg.reset_baud) == (400, 100, 2000, 2)
    assert (cfg.front_sonar, cfg.rear_sonar) == (1, 1)
    assert (cfg.rot_vel_max, cfg.trans_vel_max, cfg.rot_accel, cfg.rot_decel) == (
        150,
        3000,
        100,
        100,
    )
    assert (cfg.trans_accel, cfg.trans_decel) == (300, 300)
    assert cfg.firmware_version == "S.0"
    assert (cfg.lat_vel_top, cfg.lat_accel_top) == (9999, 9999)
    assert cfg.powerbot_charge_threshold == 0 and cfg.pdb_port is None  # MS stops here (§5.1)
    assert cfg.extra == b""
    assert cfg.to_packet() == cfg_pkt


def test_sips_sensible_and_reencode(capture: list[CapturedPacket]) -> None:
    sips = [Sip.decode(p) for p in robot_packets(capture) if p.id in (0x32, 0x33)]
    assert len(sips) == 40
    interp = SipInterpreter(params_for("p3dx-sh"))
    states = []
    for s in sips:
        assert s.to_packet().to_bytes()[2] == 0x56  # 38 + 3 x 16 (MobileSim tail, §4.1)
        assert Sip.decode(s.to_packet()) == s
        assert [r.number for r in s.sonar] == list(range(16))
        st = interp.update(s)
        states.append(st)
        assert st.battery_v == pytest.approx(13.0)
        assert s.temperature == -127 and s.digin == 0xFF
        assert len(st.sonar) == 16 and all(0.2 < r <= 5.0 for r in st.sonar.values())
        assert -math.pi < st.theta <= math.pi and st.sonar_enabled
        assert not (st.stall_left or st.stall_right or st.estop)
    assert not states[0].motors_enabled and states[2].motors_enabled  # ENABLE 1 at 0.628 s
    assert not states[-1].motors_enabled  # ENABLE 0 before CLOSE
    # drove 0.3 m straight at up to 0.2 m/s, then turned about 20 degrees in place
    last = states[-1]
    assert last.x == pytest.approx(0.299) and last.y == pytest.approx(0.002)
    assert math.degrees(last.theta) == pytest.approx(227 * math.degrees(0.001534))
    assert max(st.v for st in states) == pytest.approx(0.2)
    turning = [st for st in states if st.raw.rot_vel == 200]
    assert turning and all(st.w == pytest.approx(math.radians(20)) for st in turning)
    # the wheel-speed estimate agrees with the reported ROTVEL while turning in place
    s = turning[-1].raw
    assert (s.right_vel - s.left_vel) / 2 * 0.0056 == pytest.approx(math.radians(20), rel=0.01)


def test_host_commands_decode_and_reencode(capture: list[CapturedPacket]) -> None:
    for c in capture:
        if c.direction != "C>R":
            continue
        cmd = decode_command(Packet.from_bytes(c.data))
        arg = cmd.value if cmd.value is not None else None
        assert encode_command(cmd.command, arg) == c.data
    sent = [decode_command(Packet.from_bytes(c.data)) for c in capture if c.direction == "C>R"]
    assert [s.command for s in sent[:5]] == [0, 1, 2, Command.OPEN, Command.CONFIG]
    assert sent[3].value == 1 and sent[-1].command == Command.CLOSE
    setas = [s.value for s in sent if s.command == Command.SETA]
    assert setas == [300, -300]  # accel then decel (§3.1)


def test_client_replayed_against_capture_connects(capture: list[CapturedPacket]) -> None:
    c = ClientConnection(enable_motors=True, sonar=True)
    c.start(0.0)
    assert c.data_to_send() == capture[0].data  # SYNC0
    sent: list[bytes] = []
    events = []
    for pkt in capture:
        events += c.tick(pkt.t)
        if pkt.direction == "R>C":
            events += c.receive_data(pkt.data, pkt.t)
            sent.append(c.data_to_send())
    assert c.state is ClientState.CONNECTED
    assert sent[0] == capture[2].data and sent[1] == capture[4].data  # SYNC1, SYNC2
    assert isinstance(events[0], Connected)
    assert events[0].identity == SyncReply("AMRISim", "Pioneer", "p3dx-sh")
    assert c.identity is not None  # the geometry the session chooses for it (protocol/session.py)
    params = choose_params(c.identity)
    assert not isinstance(params, str) and params.name == "p3dx-sh"
    assert sum(isinstance(e, SipReceived) for e in events) == 40
    assert sum(isinstance(e, ConfigReceived) for e in events) == 1
    assert c.config is not None and c.config.serial_number == "SIM"
    assert len(events) == 42 and c.attempts == 1
