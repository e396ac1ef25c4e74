"""Flags shared by the client tools (`pioneer-goal`, `pioneer-monitor`): which daemon, and how
to authenticate with it.

`--user U --password-file F` (both or neither) authenticate with the daemon's usrpwd dictionary;
`--tls-ca/--tls-cert/--tls-key` with a client certificate on a ``tls/`` endpoint (mutual TLS);
`--tls-ca` alone only verifies the other side (user/password over TLS to a fleet router).
Passwords are only ever read from files (never a flag: it would show in ``ps``).
"""

from __future__ import annotations

import argparse
import signal
import threading
from pathlib import Path
from types import FrameType
from typing import Any

import zenoh

from .access import (
    client_server_tls_json5,
    client_tls_json5,
    client_usrpwd_json5,
    merge_json5,
)
from .zconf import DEFAULT_ENDPOINT, client_config


def add_client_flags(ap: argparse.ArgumentParser) -> None:
    """--name / --key-prefix / --connect and the credential flags."""
    ap.add_argument("--name", default="pioneer1", help="robot name (key prefix pioneer/NAME)")
    ap.add_argument("--key-prefix", help="full key prefix instead of pioneer/NAME")
    ap.add_argument(
        "--connect",
        action="append",
        metavar="EP",
        help=f"Zenoh endpoint of the daemon (default {DEFAULT_ENDPOINT})",
    )
    add_auth_flags(ap)


def client_setup(ap: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[str, zenoh.Config]:
    """The key prefix and the Zenoh session config the flags of `add_client_flags` ask for."""
    prefix = args.key_prefix or f"pioneer/{args.name}"
    return prefix, client_config(args.connect, auth=auth_fragment(ap, args))


def add_auth_flags(ap: argparse.ArgumentParser) -> None:
    g = ap.add_argument_group("authentication (daemon with [access] enabled)")
    g.add_argument("--user", metavar="U", help="user name (with --password-file)")
    g.add_argument("--password-file", type=Path, metavar="F", help="file holding the password")
    g.add_argument("--tls-ca", type=Path, metavar="PEM", help="CA of the daemon certificate")
    g.add_argument("--tls-cert", type=Path, metavar="PEM", help="client certificate")
    g.add_argument("--tls-key", type=Path, metavar="PEM", help="client private key (chmod 600)")


def auth_fragment(ap: argparse.ArgumentParser, args: argparse.Namespace) -> dict[str, Any] | None:
    """Zenoh config fragment for the flags given (None: none); bad flags or files -> ap.error."""
    frag: dict[str, Any] = {}
    try:
        if (args.user is None) != (args.password_file is None):
            ap.error("--user and --password-file go together")
        if args.user is not None:
            frag = merge_json5(frag, client_usrpwd_json5(args.user, args.password_file))
        tls = (args.tls_ca, args.tls_cert, args.tls_key)
        if (args.tls_cert is None) != (args.tls_key is None) or (
            args.tls_cert is not None and args.tls_ca is None
        ):
            ap.error("--tls-cert and --tls-key go together, with --tls-ca")
        if all(t is not None for t in tls):
            frag = merge_json5(frag, client_tls_json5(*tls))
        elif args.tls_ca is not None:
            frag = merge_json5(frag, client_server_tls_json5(args.tls_ca))
    except ValueError as e:
        ap.error(str(e))
    return frag or None


def stop_on_signals() -> threading.Event:
    """An event that SIGTERM or SIGINT sets: the long-running tools' clean stop."""
    stop = threading.Event()

    def on_signal(_s: int, _f: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    return stop
