"""Zenoh session configuration shared by the daemon and the client tools (ecosystem.md §3.2)."""

from __future__ import annotations

import json
from collections.abc import Sequence

import zenoh

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def session_config(
    *,
    mode: str = "peer",
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    multicast_scouting: bool = False,
) -> zenoh.Config:
    """Explicit endpoints; scouting off unless asked (a peer would otherwise join any LAN peer)."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(multicast_scouting))
    conf.insert_json5("scouting/gossip/enabled", json.dumps(multicast_scouting))
    return conf


def client_config(connect: Sequence[str] | None = None, mode: str = "peer") -> zenoh.Config:
    """A tool session (pioneer-goal, pioneer-monitor, demo, tests): connects, listens nowhere."""
    return session_config(mode=mode, connect=list(connect or [DEFAULT_ENDPOINT]))
