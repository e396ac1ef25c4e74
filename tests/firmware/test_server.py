"""ServerConnection (robot-side handshake, §2.1/§10) with real bytes, in process."""

from __future__ import annotations

from protocol import SyncReply, encode_command, frame
from protocol.server import (
    Closed,
    CommandReceived,
    HandshakeReset,
    Opened,
    ServerConnection,
    ServerState,
)

ID = SyncReply("MobileSim", "Pioneer", "p3dx")
SYNC = [encode_command(i) for i in range(3)]


def synced() -> ServerConnection:
    s = ServerConnection(ID)
    for b in SYNC:
        s.receive_data(b, 0.0)
    s.data_to_send()
    return s


def test_aria_handshake_with_wms2_junk_and_golden_replies() -> None:
    s = ServerConnection(ID)
    assert s.receive_data(b"WMS2\r" + SYNC[0], 0.0) == []
    assert s.data_to_send() == bytes.fromhex("fafb03000000")  # §2.1 verbatim echo
    s.receive_data(SYNC[1], 0.1)
    assert s.data_to_send() == bytes.fromhex("fafb03010001")
    s.receive_data(SYNC[2], 0.2)
    # §8.2 golden SYNC2 reply "MobileSim" / "Pioneer" / "p3dx"
    assert s.data_to_send() == bytes.fromhex(
        "fafb1a024d6f62696c6553696d0050696f6e65657200703364780093 45".replace(" ", "")
    )
    assert s.state is ServerState.SYNCED
    assert s.receive_data(encode_command(1, 1), 0.3) == [Opened()]  # ARIA: OPEN int 1
    assert s.state is ServerState.OPEN


def test_open_without_argument_p2os_style() -> None:
    s = synced()
    assert s.receive_data(encode_command(1), 0.0) == [Opened()]
    ev = s.receive_data(encode_command(0), 0.1)  # p2os PULSE right after OPEN
    assert isinstance(ev[0], CommandReceived) and ev[0].cmd.command == 0


def test_out_of_sequence_resets_to_expect_sync0() -> None:
    s = ServerConnection(ID)
    s.receive_data(SYNC[0], 0.0)
    s.data_to_send()
    ev = s.receive_data(SYNC[2], 0.1)  # skipped SYNC1
    assert isinstance(ev[0], HandshakeReset) and s.state is ServerState.WAIT
    assert s.data_to_send() == b""
    s.receive_data(SYNC[1], 0.2)  # SYNC1 in WAIT: ignored, stays silent
    assert s.data_to_send() == b"" and s.state is ServerState.WAIT


def test_sync0_mid_handshake_restarts_and_is_echoed() -> None:
    s = ServerConnection(ID)
    s.receive_data(SYNC[0] + SYNC[1], 0.0)
    s.data_to_send()
    ev = s.receive_data(SYNC[0], 0.1)
    assert isinstance(ev[0], HandshakeReset)
    assert s.data_to_send() == SYNC[0] and s.state is ServerState.SYNC1


def test_corrupt_packet_during_handshake_resets() -> None:
    s = ServerConnection(ID)
    s.receive_data(SYNC[0], 0.0)
    bad = bytearray(SYNC[1])
    bad[-1] ^= 0xFF
    ev = s.receive_data(bytes(bad), 0.1)
    assert any(isinstance(e, HandshakeReset) for e in ev)
    assert s.state is ServerState.WAIT


def test_close_before_sync_is_ignored_and_close_after_open() -> None:
    s = ServerConnection(ID)
    for b in (encode_command(2, 1), encode_command(1, 1), encode_command(2)):
        assert s.receive_data(b, 0.0) == []
    assert s.state is ServerState.WAIT and s.data_to_send() == b""
    s = synced()
    s.receive_data(encode_command(1, 1), 0.0)
    assert s.receive_data(encode_command(2, 1), 0.1) == [Closed()]
    assert s.state is ServerState.WAIT


def test_sync0_while_open_is_a_pulse_robot_stays_open() -> None:
    s = synced()
    s.receive_data(encode_command(1, 1), 0.0)
    ev = s.receive_data(b"WMS2\r" + SYNC[0], 5.0)  # a new client starting over
    assert len(ev) == 1 and isinstance(ev[0], CommandReceived)
    assert s.state is ServerState.OPEN and s.data_to_send() == b""  # no echo: SIPs continue
    assert s.last_packet_time == 5.0


def test_commands_split_across_reads_and_junk_while_open() -> None:
    s = synced()
    s.receive_data(encode_command(1, 1), 0.0)
    data = b"\x00\xfa" + encode_command(11, -300) + frame(bytes([200]))
    evs = [e for i in range(len(data)) for e in s.receive_data(data[i : i + 1], 1.0)]
    cmds = [e.cmd for e in evs if isinstance(e, CommandReceived)]
    assert [(c.command, c.value) for c in cmds] == [(11, -300), (200, None)]
