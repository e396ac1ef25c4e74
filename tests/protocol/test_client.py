"""ClientConnection handshake (§2.1/§2.2): retries, still-open recovery, failures, events."""

from __future__ import annotations

import pytest

from protocol import (
    ClientConnection,
    ClientState,
    ConfigPacket,
    ConfigReceived,
    Connected,
    EncoderPacket,
    EncoderReceived,
    HandshakeFailed,
    OtherPacket,
    Packet,
    ProtocolError,
    RobotWasOpen,
    ServerConnection,
    ServerState,
    SimStat,
    SimStatReceived,
    Sip,
    SipReceived,
    StreamDecoder,
    SyncReply,
    commands_si,
    decode_command,
)
from protocol.server import Closed, CommandReceived, Opened

from .conftest import h

IDENT = SyncReply("MobileSim", "Pioneer", "p3dx-sh")
SYNC = [h("FA FB 03 00 00 00"), h("FA FB 03 01 00 01"), h("FA FB 03 02 00 02")]
CLOSE1 = h("FA FB 06 02 3B 01 00 03 3B")
OPEN1 = h("FA FB 06 01 3B 01 00 02 3B")
SIP = Sip(flags=0x1F).to_bytes()


def commands(data: bytes) -> list[tuple[int, int | None]]:
    return [(c.command, c.value) for c in map(decode_command, StreamDecoder().feed(data))]


def connect_scripted(c: ClientConnection, t: float = 0.0) -> list[object]:
    """Answer SYNC0/1/2 the way a robot does; returns the events."""
    events: list[object] = []
    for n in range(2):
        assert c.data_to_send() == SYNC[n]
        events += c.receive_data(Packet(n).to_bytes(), t)
    assert c.data_to_send() == SYNC[2]
    events += c.receive_data(IDENT.to_bytes(), t)
    return events


def test_happy_path_queues_open_enable_sonar_config() -> None:
    c = ClientConnection()
    c.start(0.0)
    events = connect_scripted(c)
    assert events == [Connected(IDENT)] and c.state is ClientState.CONNECTED
    assert c.data_to_send() == (
        OPEN1 + commands_si.enable(True) + commands_si.sonar(True) + commands_si.config()
    )
    assert c.identity == IDENT and c.attempts == 1


def test_options_motors_off_sonar_off() -> None:
    c = ClientConnection(enable_motors=False, sonar=False)
    c.start(0.0)
    connect_scripted(c)
    assert commands(c.data_to_send()) == [(1, 1), (28, 0), (18, 1)]


def test_config_request_repeated_until_configpac() -> None:
    c = ClientConnection()
    c.start(0.0)
    connect_scripted(c, 0.0)
    c.data_to_send()
    for t in (0.1, 0.25, 0.5):
        c.tick(t)
    assert commands(c.data_to_send()) == [(18, 1), (18, 1)]  # at 0.25 and 0.5
    cfg = ConfigPacket(robot_type="Pioneer", subtype="p3dx-sh", serial_number="SIM")
    assert c.receive_data(cfg.to_bytes(), 0.6) == [ConfigReceived(cfg)]
    c.tick(0.8)
    assert c.data_to_send() == b"" and c.config == cfg
    c2 = ClientConnection()
    c2.start(0.0)
    connect_scripted(c2, 0.0)
    c2.data_to_send()
    for i in range(1, 30):
        c2.tick(i * 0.1)
    assert len(commands(c2.data_to_send())) == 4  # gives up after config_timeout (1 s)


def test_retry_after_reply_timeout() -> None:
    c = ClientConnection(reply_timeout=1.0)
    c.start(0.0)
    assert c.data_to_send() == SYNC[0]
    assert c.tick(0.99) == [] and c.data_to_send() == b""
    assert c.tick(1.0) == [] and c.data_to_send() == SYNC[0]  # resent
    assert c.attempts == 2
    assert c.receive_data(Packet(0).to_bytes(), 1.2) == []
    assert c.data_to_send() == SYNC[1]
    # SYNC1's echo lost: restart at SYNC0 (the robot has reset itself)
    c.tick(2.3)
    assert c.data_to_send() == SYNC[0] and c.state is ClientState.SYNC0
    assert connect_scripted_from_sync0(c, 2.5) == [Connected(IDENT)]
    assert c.attempts == 3


def connect_scripted_from_sync0(c: ClientConnection, t: float) -> list[object]:
    ev: list[object] = list(c.receive_data(Packet(0).to_bytes(), t))
    assert c.data_to_send() == SYNC[1]
    ev += c.receive_data(Packet(1).to_bytes(), t)
    assert c.data_to_send() == SYNC[2]
    return ev + c.receive_data(IDENT.to_bytes(), t)


def test_timeout_failure_is_bounded_and_dislodges_once() -> None:
    c = ClientConnection(reply_timeout=0.5, max_attempts=6)
    c.start(0.0)
    sent = c.data_to_send()
    events = []
    t = 0.0
    while c.state is not ClientState.FAILED and t < 100:
        t += 0.1
        events += c.tick(round(t, 1))
        sent += c.data_to_send()
    assert c.state is ClientState.FAILED and t == pytest.approx(3.0)
    assert len(events) == 1 and isinstance(events[0], HandshakeFailed)
    assert "6 attempts" in events[0].reason and "no reply to SYNC0" in events[0].reason
    assert c.failure == events[0].reason
    # CLOSE at the 2nd miss, OPEN (dislodge) after the 3rd (§2.2)
    assert (
        commands(sent) == [(0, None)] * 2 + [(2, 1)] + [(0, None)] * 2 + [(1, 1)] + [(0, None)] * 2
    )
    assert c.tick(10.0) == [] and c.receive_data(SYNC[0], 10.0) == []
    with pytest.raises(ProtocolError):
        c.send(commands_si.pulse())


def test_still_open_robot_gets_close_then_resync() -> None:
    c = ClientConnection()
    c.start(0.0)
    c.data_to_send()
    ev = c.receive_data(SIP, 0.05)
    assert ev == [RobotWasOpen()] and c.data_to_send() == CLOSE1
    ev = c.receive_data(SIP + SIP, 0.15)  # CLOSE for every further SIP, no second event
    assert ev == [] and c.data_to_send() == CLOSE1 + CLOSE1
    assert c.receive_data(Packet(0).to_bytes(), 0.17) == []  # ignored while draining
    c.tick(0.24)
    assert c.data_to_send() == b""
    c.tick(0.25)  # close_wait (0.2 s) elapsed: restart at SYNC0
    assert c.data_to_send() == SYNC[0] and c.attempts == 2
    assert connect_scripted_from_sync0(c, 0.3) == [Connected(IDENT)]


def test_wrong_ids_restart_at_sync0() -> None:
    c = ClientConnection()
    c.start(0.0)
    c.data_to_send()
    c.receive_data(Packet(0).to_bytes(), 0.1)
    assert c.data_to_send() == SYNC[1]
    assert c.receive_data(Packet(0).to_bytes(), 0.1) == []  # late duplicate echo: ignored
    assert c.data_to_send() == b""
    c.receive_data(Packet(0x20).to_bytes(), 0.2)  # wrong ID
    assert c.data_to_send() == SYNC[0] and c.state is ClientState.SYNC0
    assert c.receive_data(Packet(2).to_bytes(), 0.25) == []  # stale reply, keep waiting
    c.receive_data(Packet(0).to_bytes(), 0.3)
    c.receive_data(Packet(1).to_bytes(), 0.3)
    assert c.data_to_send() == SYNC[1] + SYNC[2]
    c.receive_data(Packet(2, b"no strings").to_bytes(), 0.4)  # bad SYNC2 reply
    assert c.data_to_send() == SYNC[0]
    c.receive_data(Packet(0xFF).to_bytes() + b"\xfa\xfb\x40", 0.5)  # controller reset
    assert c.data_to_send() == SYNC[0] and c.decoder.buffered == 0
    assert connect_scripted_from_sync0(c, 0.6) == [Connected(IDENT)]
    assert c.attempts == 4


def test_wrong_ids_forever_fail() -> None:
    c = ClientConnection(max_attempts=3)
    c.start(0.0)
    events = []
    for i in range(5):
        events += c.receive_data(Packet(0x90).to_bytes(), 0.1 * i)
    assert c.state is ClientState.FAILED
    assert [type(e) for e in events] == [HandshakeFailed]
    assert "unexpected packet 0x90" in c.failure  # type: ignore[operator]


def test_still_open_forever_fails() -> None:
    c = ClientConnection(max_attempts=3)
    c.start(0.0)
    events = []
    t = 0.0
    while c.state is not ClientState.FAILED and t < 10:
        t += 0.1
        events += c.receive_data(SIP, t)
        events += c.tick(t)
    assert c.state is ClientState.FAILED
    assert sum(isinstance(e, RobotWasOpen) for e in events) == 3
    assert isinstance(events[-1], HandshakeFailed) and "still open" in events[-1].reason


def test_connected_events_and_close() -> None:
    c = ClientConnection()
    c.start(0.0)
    connect_scripted(c)
    c.data_to_send()
    enc = EncoderPacket(10, -10)
    stat = SimStat(x=5)
    data = SIP + enc.to_bytes() + stat.to_bytes() + Packet(0xF0, b"\x01").to_bytes()
    data += Packet(0x32, b"\x00").to_bytes()  # undecodable SIP
    ev = c.receive_data(data, 1.0)
    assert ev[0] == SipReceived(Sip(flags=0x1F))
    assert ev[1] == EncoderReceived(enc) and ev[2] == SimStatReceived(stat)
    assert ev[3] == OtherPacket(Packet(0xF0, b"\x01"))
    assert isinstance(ev[4], OtherPacket) and ev[4].error
    c.send(commands_si.vel(0.2))
    assert c.data_to_send() == commands_si.vel(0.2)
    c.close()
    assert c.state is ClientState.CLOSED
    assert c.data_to_send() == commands_si.stop() + CLOSE1
    assert c.receive_data(SIP, 2.0) == []
    with pytest.raises(ProtocolError):
        c.start(3.0)


def _pump(
    c: ClientConnection, s: ServerConnection, t: float, sip: bool
) -> tuple[list[object], list[object]]:
    cev: list[object] = list(c.tick(t))
    sev: list[object] = list(s.receive_data(c.data_to_send(), t))
    if sip and s.state is ServerState.OPEN:
        s.send(SIP)
    cev += c.receive_data(s.data_to_send(), t)
    return cev, sev


def test_against_server_connection_including_still_open() -> None:
    s = ServerConnection(identity=IDENT)
    c = ClientConnection()
    c.start(0.0)
    cev: list[object] = []
    sev: list[object] = []
    for i in range(1, 20):
        a, b = _pump(c, s, i * 0.1, sip=True)
        cev += a
        sev += b
    assert c.state is ClientState.CONNECTED and s.state is ServerState.OPEN
    assert cev[0] == Connected(IDENT) and isinstance(cev[-1], SipReceived)
    assert isinstance(sev[0], Opened)
    got = [e.cmd.command for e in sev if isinstance(e, CommandReceived)]
    assert got[:3] == [4, 28, 18]  # ENABLE, SONAR, CONFIG
    # the host process dies without CLOSE; a new client finds the robot still open
    c2 = ClientConnection()
    c2.start(2.0)
    cev, sev = [], []
    for i in range(21, 60):
        a, b = _pump(c2, s, i * 0.1, sip=True)
        cev += a
        sev += b
    assert c2.state is ClientState.CONNECTED and s.state is ServerState.OPEN
    assert RobotWasOpen() in cev and Connected(IDENT) in cev
    assert any(isinstance(e, Closed) for e in sev)
    assert c2.attempts == 2


def test_unheard_open_robot_is_closed_at_second_miss() -> None:
    # robot->host direction dead: the robot never hears back, SYNC0 = PULSE keeps it alive
    s = ServerConnection(identity=IDENT)
    first = ClientConnection()
    first.start(0.0)
    for i in range(1, 10):
        _pump(first, s, i * 0.1, sip=True)
    assert s.state is ServerState.OPEN
    c = ClientConnection(reply_timeout=1.0)
    c.start(1.0)
    sev: list[object] = []
    t = 1.0
    while t < 3.6:
        t = round(t + 0.1, 1)
        c.tick(t)
        sev += s.receive_data(c.data_to_send(), t)
        s.data_to_send()  # lost
    assert any(isinstance(e, Closed) for e in sev) and s.state is not ServerState.OPEN


def test_reply_hidden_behind_garbage_header_recovered_on_timeout() -> None:
    c = ClientConnection(reply_timeout=1.0)
    c.start(0.0)
    c.data_to_send()
    assert c.receive_data(b"\xfa\xfb\xf0" + Packet(0).to_bytes(), 0.1) == []  # count 240
    assert c.data_to_send() == b""
    c.tick(1.0)  # timeout: the echo is found inside the abandoned candidate
    assert c.state is ClientState.SYNC1 and c.data_to_send() == SYNC[1]
    assert c.attempts == 1 and c.decoder.stats.abandoned == 1
