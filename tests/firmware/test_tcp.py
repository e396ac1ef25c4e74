"""Real `python -m sim_firmware --tcp` processes on 127.0.0.1 (MobileSim-style, §7.1)."""

from __future__ import annotations

import signal
import socket
import time
from collections.abc import Callable

from protocol import ClientConnection, ConfigReceived, Connected, SipReceived, encode_command
from sim_firmware.launch import free_port

from .conftest import TIMEOUT, Client, Link, SimProcess, is_a, wait_for

SimFactory = Callable[..., SimProcess]


def tcp_sim(sim_factory: SimFactory, *extra: str) -> SimProcess:
    port = free_port()
    sim = sim_factory("--world", "office", "--tcp", f"127.0.0.1:{port}", *extra)
    assert sim.ready == f"TCP 127.0.0.1:{port}"
    return sim


def connect(where: str) -> Client:
    c = Client(Link(where, tcp=True), ClientConnection())
    c.start()
    c.until(is_a(Connected))
    return c


def test_tcp_handshake_identity_and_mobilesim_layout(sim_factory: SimFactory) -> None:
    sim = tcp_sim(sim_factory)
    c = connect(sim.where)
    assert c.conn.identity is not None and c.conn.identity.name == "MobileSim"
    ev = c.until(is_a(ConfigReceived))
    assert isinstance(ev, ConfigReceived) and ev.cfg.serial_number == "SIM"
    sip = c.until(is_a(SipReceived))
    assert isinstance(sip, SipReceived)
    assert sip.sip.packet_id == 0x32 and sip.sip.temperature == -127  # MS tail through SOC
    assert len(sip.sip.sonar) == 16
    c.link.close()


def test_close_closes_socket_and_next_client_connects(sim_factory: SimFactory) -> None:
    sim = tcp_sim(sim_factory, "--time-scale", "2")
    c = connect(sim.where)
    c.until(is_a(SipReceived))
    c.conn.close()
    c.flush()
    end = time.monotonic() + TIMEOUT
    while not c.link.eof and time.monotonic() < end:  # MS closes the socket on CLOSE
        c.link.poll()
    assert c.link.eof
    c.link.close()
    c2 = connect(sim.where)
    c2.until(is_a(SipReceived))
    c2.link.close()


def test_disconnect_without_close_ends_session(sim_factory: SimFactory) -> None:
    sim = tcp_sim(sim_factory)
    c = connect(sim.where)
    c.until(is_a(SipReceived))
    c.link.close()
    wait_for(lambda: "client connection closed" in sim.stderr())
    c2 = connect(sim.where)  # a fresh handshake, no still-open robot over TCP
    assert not any(type(e).__name__ == "RobotWasOpen" for _, e in c2.events)
    c2.link.close()


def test_one_client_at_a_time(sim_factory: SimFactory) -> None:
    sim = tcp_sim(sim_factory)
    c = connect(sim.where)
    host, port = sim.where.split(":")
    waiting = socket.create_connection((host, int(port)), timeout=TIMEOUT)
    waiting.sendall(encode_command(0))
    waiting.settimeout(0.5)
    c.until(is_a(SipReceived))
    try:
        got = waiting.recv(100)
    except TimeoutError:
        got = b""
    assert got == b""  # queued, not served while the first client is connected
    c.link.close()
    waiting.settimeout(TIMEOUT)
    waiting.sendall(encode_command(0))
    assert waiting.recv(100)[:6] == encode_command(0)  # served next: SYNC0 echoed
    waiting.close()
    assert sim.stop(signal.SIGTERM) == 0


def test_sigusr1_unplug_drops_client_and_refuses_then_recovers(sim_factory: SimFactory) -> None:
    sim = tcp_sim(sim_factory, "--unplug-seconds", "60")  # ended by SIGUSR2 below
    c = connect(sim.where)
    c.until(is_a(SipReceived))
    sim.send_signal(signal.SIGUSR1)
    end = time.monotonic() + TIMEOUT
    while not c.link.eof and time.monotonic() < end:
        c.link.poll()
    assert c.link.eof
    c.link.close()
    host, port = sim.where.split(":")
    wait_for(lambda: "UNPLUG" in sim.stderr())
    try:
        socket.create_connection((host, int(port)), timeout=1.0).close()
        refused = False
    except ConnectionRefusedError:
        refused = True
    assert refused  # no listener while the cable is out
    sim.send_signal(signal.SIGUSR2)  # plug back now (an event, not a race with the outage)
    wait_for(lambda: "REPLUG" in sim.stderr())
    c2 = connect(sim.where)
    c2.until(is_a(SipReceived))
    c2.link.close()
