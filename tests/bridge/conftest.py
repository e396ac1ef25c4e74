"""Shared fixtures: free loopback ports, Zenoh client sessions (peer, scouting off)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import zenoh

from bridge.zconf import client_config
from sim_firmware.launch import free_port


@pytest.fixture
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


def open_client(ep: str) -> zenoh.Session:
    return zenoh.open(client_config([ep]))


@pytest.fixture
def client_factory() -> Iterator[object]:
    sessions: list[zenoh.Session] = []

    def make(ep: str) -> zenoh.Session:
        s = open_client(ep)
        sessions.append(s)
        return s

    yield make
    for s in sessions:
        s.close()
