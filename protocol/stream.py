"""Incremental packet decoder for an arbitrary byte stream (docs/protocol.md §1.1, §1.6, §1.7).

Unlike ARIA (§1.7) it finds FA FB after a stray FA, and after rejecting a candidate (bad
checksum, impossible count) it rescans from the byte after its FA, so a packet hidden inside
the rejected bytes is not lost.
"""

from __future__ import annotations

from dataclasses import dataclass

from .framing import HEADER, MAX_COUNT, MIN_COUNT, Packet, checksum

_FA = 0xFA


@dataclass
class DecoderStats:
    packets: int = 0  # packets returned
    bad_checksum: int = 0  # candidates rejected for their checksum
    bad_length: int = 0  # candidates rejected for a count < 3 or > 249
    junk_bytes: int = 0  # bytes skipped while looking for FA FB
    overflow: int = 0  # candidates dropped because they would not fit in max_buffer
    abandoned: int = 0  # incomplete candidates given up by drop_partial()


class StreamDecoder:
    """Feed chunks, get packets. Never raises on input; every defect is counted in `.stats`."""

    def __init__(self, max_buffer: int = 4096) -> None:
        if max_buffer < 6:
            raise ValueError("max_buffer must hold at least the smallest packet (6 bytes)")
        self.max_buffer = max_buffer
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._need = 0  # length of the pending candidate, 0 if none

    @property
    def buffered(self) -> int:
        """Bytes held waiting for the rest of a packet."""
        return len(self._buf)

    def reset(self) -> None:
        self._buf.clear()
        self._need = 0

    def feed(
        self, data: bytes | bytearray | memoryview, stop_after: frozenset[int] = frozenset()
    ) -> list[Packet]:
        """Append `data` and return every complete packet, in stream order. With `stop_after`,
        stop after the first packet with one of those IDs: the rest stays buffered for the next
        call (``feed(b"")`` takes it), so a caller can act on e.g. a SIP before it frames the
        packets that came with it."""
        buf = self._buf
        if len(buf) + len(data) < self._need:  # fast path: still inside a pending candidate
            buf += data
            return []
        step = self.max_buffer
        if len(data) <= step:
            return self._scan(data, 0, stop_after)
        view = memoryview(data)
        out: list[Packet] = []
        for i in range(0, len(view), step):  # keeps the buffer bounded by max_buffer + 252
            out += self._scan(view[i : i + step], 0)
        return out

    def drop_partial(self) -> list[Packet]:
        """Give up on a buffered incomplete candidate (e.g. its count byte was garbage and the
        link went quiet) and rescan the bytes after its FA. Call on a reply timeout."""
        if len(self._buf) < 3:
            return []
        self.stats.abandoned += 1
        return self._scan(b"", 1)

    def _scan(
        self,
        data: bytes | bytearray | memoryview,
        pos: int,
        stop_after: frozenset[int] = frozenset(),
    ) -> list[Packet]:
        buf = self._buf
        buf += data
        out: list[Packet] = []
        stats = self.stats
        n = len(buf)
        self._need = 0
        while True:
            start = buf.find(HEADER, pos)
            if start < 0:
                # keep a trailing FA: it may be the first half of a header
                keep = n - 1 if n > pos and buf[n - 1] == _FA else n
                stats.junk_bytes += keep - pos
                pos = keep
                break
            stats.junk_bytes += start - pos
            pos = start
            if n - pos < 3:
                break
            count = buf[pos + 2]
            if count < MIN_COUNT or count > MAX_COUNT:
                stats.bad_length += 1
                pos += 1  # rescan from the byte after FA
                continue
            end = pos + count + 3
            if count + 3 > self.max_buffer:
                stats.overflow += 1
                pos += 1
                continue
            if end > n:
                self._need = end - pos
                break  # wait for the rest
            body = buf[pos + 3 : end - 2]
            if checksum(body) != (buf[end - 2] << 8) | buf[end - 1]:
                stats.bad_checksum += 1
                pos += 1
                continue
            out.append(Packet(body[0], bytes(body[1:])))
            pos = end
            if body[0] in stop_after:
                break
        if pos:
            del buf[:pos]
        stats.packets += len(out)
        return out
