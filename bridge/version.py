"""`--version` for every command: the installed distribution's version and the API schema."""

from __future__ import annotations

import argparse
from importlib import metadata

from .messages import SCHEMA_VERSION


def version_text() -> str:
    try:
        v = metadata.version("pioneer-bridge")
    except metadata.PackageNotFoundError:
        v = "unknown (not installed)"
    return f"pioneer-bridge {v} (Zenoh API schema {SCHEMA_VERSION})"


def add_version_flag(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--version", action="version", version=f"%(prog)s: {version_text()}")
