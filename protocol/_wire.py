"""Little-endian field reader/writer shared by the packet codecs (§0 conventions)."""

from __future__ import annotations

import struct

from .errors import ProtocolError

_FMT = {"u8": "<B", "s8": "<b", "u16": "<H", "s16": "<h", "u32": "<I", "s32": "<i"}
_STRUCTS = {k: struct.Struct(v) for k, v in _FMT.items()}


class Reader:
    """Sequential reader over a payload; short reads raise ProtocolError."""

    __slots__ = ("data", "pos")

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.pos = 0

    @property
    def remaining(self) -> int:
        return len(self.data) - self.pos

    def read(self, kind: str) -> int:
        s = _STRUCTS[kind]
        if self.remaining < s.size:
            raise ProtocolError(f"truncated {kind} at offset {self.pos}")
        (v,) = s.unpack_from(self.data, self.pos)
        self.pos += s.size
        return int(v)

    def read_str(self) -> str:
        """NUL-terminated string (§1.5), latin-1 so every byte round-trips."""
        end = self.data.find(b"\x00", self.pos)
        if end < 0:
            raise ProtocolError(f"unterminated string at offset {self.pos}")
        s = self.data[self.pos : end].decode("latin-1")
        self.pos = end + 1
        return s

    def rest(self) -> bytes:
        b = self.data[self.pos :]
        self.pos = len(self.data)
        return b


def size_of(kind: str) -> int:
    return _STRUCTS[kind].size


def pack(kind: str, value: int) -> bytes:
    try:
        return _STRUCTS[kind].pack(value)
    except struct.error as e:
        raise ProtocolError(f"{kind} field cannot hold {value!r}: {e}") from None


def pack_str(value: str) -> bytes:
    try:
        raw = value.encode("latin-1")
    except UnicodeEncodeError as e:
        raise ProtocolError(f"string {value!r} is not latin-1") from e
    if b"\x00" in raw:
        raise ProtocolError(f"string {value!r} contains NUL")
    return raw + b"\x00"
