"""Zenoh session configuration shared by the daemon and the client tools.

See docs/platform-notes.md, Zenoh sessions.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

import zenoh

from .access import apply_json5

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def session_config(
    *,
    mode: str = "peer",
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    multicast_scouting: bool = False,
    extra: Mapping[str, Any] | None = None,
) -> zenoh.Config:
    """Explicit endpoints; scouting off unless asked (a peer would otherwise join any LAN peer).
    ``extra`` (e.g. ``access.access_json5``) is merged last, leaf by leaf. Never log the result:
    it may hold a password."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(multicast_scouting))
    conf.insert_json5("scouting/gossip/enabled", json.dumps(multicast_scouting))
    if extra:
        apply_json5(conf, extra)
    return conf


def client_config(
    connect: Sequence[str] | None = None,
    mode: str = "peer",
    auth: Mapping[str, Any] | None = None,
) -> zenoh.Config:
    """A tool session (pioneer-goal, pioneer-monitor, demo, tests): connects, listens nowhere.
    ``auth``: ``access.client_usrpwd_json5(...)`` and/or ``access.client_tls_json5(...)``."""
    return session_config(mode=mode, connect=list(connect or [DEFAULT_ENDPOINT]), extra=auth)
