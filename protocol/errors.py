"""The single error type of the protocol package."""

from __future__ import annotations


class ProtocolError(ValueError):
    """Malformed or unexpected protocol data (bad frame, checksum, field, unknown robot)."""
