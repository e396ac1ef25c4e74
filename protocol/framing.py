"""Packet framing and checksum (docs/protocol.md §1.1, §1.2, §1.6)."""

from __future__ import annotations

import struct
from dataclasses import dataclass

from .errors import ProtocolError

HEADER = b"\xfa\xfb"
MIN_COUNT = 3  # ID + 2 checksum bytes (§1.6: reject counts below 3)
MAX_COUNT = 249  # MAN AROS p.40 "Maximum of 249"
MAX_PAYLOAD = MAX_COUNT - 3  # bytes after the ID
# §1.6 recommends staying at <= 200 bytes in total when sending; we accept up to MAX_COUNT.

# One cached big-endian u16 unpacker per pair count: sum() of all words then & 0xFFFF equals
# adding with 16-bit truncation after each step (§1.2).
_WORDS = [struct.Struct(f">{n}H") for n in range(MAX_COUNT // 2 + 2)]


def checksum(body: bytes | bytearray | memoryview) -> int:
    """§1.2 checksum of `body` (ID + payload): big-endian word sum mod 2^16, XOR odd last byte."""
    n = len(body)
    c = sum(_WORDS[n >> 1].unpack_from(body)) & 0xFFFF if n < 2 * len(_WORDS) else _slow(body)
    if n & 1:
        c ^= body[n - 1]
    return c


def _slow(body: bytes | bytearray | memoryview) -> int:
    n = len(body) >> 1
    return sum(struct.unpack_from(f">{n}H", body)) & 0xFFFF


def frame(body: bytes | bytearray) -> bytes:
    """Frame `body` (ID + payload) as FA FB N body CK_hi CK_lo (§1.1)."""
    n = len(body) + 2
    if not MIN_COUNT <= n <= MAX_COUNT:
        raise ProtocolError(f"body of {len(body)} bytes gives count {n}, outside 3..{MAX_COUNT}")
    c = checksum(body)
    return HEADER + bytes((n,)) + bytes(body) + bytes((c >> 8, c & 0xFF))


@dataclass(frozen=True, slots=True)
class Packet:
    """One framed packet: `id` (command number or packet type) and the bytes after it."""

    id: int
    payload: bytes = b""

    def __post_init__(self) -> None:
        if not 0 <= self.id <= 0xFF:
            raise ProtocolError(f"packet id {self.id} outside 0..255")
        if len(self.payload) > MAX_PAYLOAD:
            raise ProtocolError(f"payload of {len(self.payload)} bytes exceeds {MAX_PAYLOAD}")

    def to_bytes(self) -> bytes:
        return frame(bytes((self.id,)) + self.payload)

    @classmethod
    def from_bytes(cls, data: bytes | bytearray) -> Packet:
        """Parse exactly one framed packet; any defect raises ProtocolError."""
        if len(data) < 6 or data[:2] != HEADER:
            raise ProtocolError(f"not a packet: {bytes(data[:8]).hex(' ')}")
        n = data[2]
        if not MIN_COUNT <= n <= MAX_COUNT:
            raise ProtocolError(f"impossible byte count {n}")
        if len(data) != n + 3:
            raise ProtocolError(f"count {n} needs {n + 3} bytes, got {len(data)}")
        body = data[3 : n + 1]
        got = (data[n + 1] << 8) | data[n + 2]
        want = checksum(body)
        if got != want:
            raise ProtocolError(f"bad checksum {got:#06x}, expected {want:#06x}")
        return cls(body[0], bytes(body[1:]))
