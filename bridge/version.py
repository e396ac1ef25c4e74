"""`--version` for every command: the installed distribution's version and the API schema."""

from __future__ import annotations

import argparse
from importlib import metadata, util

from .messages import SCHEMA_VERSION


def version_text() -> str:
    try:
        v = metadata.version("pioneer-bridge")
    except metadata.PackageNotFoundError:
        v = "unknown (not installed)"
    return f"pioneer-bridge {v} (Zenoh API schema {SCHEMA_VERSION}, control: {control_build()})"


def control_build(module: str = "control.navigator") -> str:
    """Which build of control/ this process would import: ``pure`` (the source) or ``mypyc``
    (the compiled install's extension modules, docs/compiled.md); found without importing it."""
    spec = util.find_spec(module)
    origin = spec.origin if spec is not None else None
    return "pure" if origin is None or origin.endswith(".py") else "mypyc"


def add_version_flag(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--version", action="version", version=f"%(prog)s: {version_text()}")
