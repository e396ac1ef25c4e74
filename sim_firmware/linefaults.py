"""The line-fault model shared by linetap (a relay process) and the ``faulty://`` pyserial
handler (in-process): a lossless framer that splits a byte stream into packets and raw runs with
arrival times, and seeded per-packet faults (drop, duplicate, truncate, checksum corruption, a
flipped bit, a garbage burst, delays), put together per direction as ``FaultyDirection``, which
both callers use. Framing rules: ARIA packets ``FA FB N body CK`` (protocol/framing.py); bytes
that are no valid packet are passed on raw, never lost."""

from __future__ import annotations

import random
from dataclasses import dataclass, fields
from typing import Any

from protocol.framing import HEADER, MAX_COUNT, MIN_COUNT, checksum

PARTIAL_FLUSH_S = 0.25  # an incomplete packet held longer than this is relayed as raw bytes


@dataclass
class Faults:
    """Fault probabilities per packet (0..1) and delays (s) for one direction."""

    drop: float = 0.0  # packet not relayed
    duplicate: float = 0.0  # packet relayed twice
    truncate: float = 0.0  # packet cut to a random shorter length
    checksum: float = 0.0  # checksum bytes corrupted (§1.2)
    bitflip: float = 0.0  # one random bit of the packet flipped
    garbage: float = 0.0  # a burst of random bytes before the packet
    garbage_len: int = 32  # burst length 1..garbage_len
    delay: float = 0.0  # constant extra latency for every byte (order kept)
    delay_p: float = 0.0  # fraction of packets held back an extra `delay_extra` s (reorders)
    delay_extra: float = 0.2

    def update(self, values: dict[str, Any]) -> None:
        known = {f.name: f.type for f in fields(self)}
        for key, value in values.items():
            if key not in known:
                raise ValueError(f"unknown fault {key!r}; known: {sorted(known)}")
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"fault {key!r} must be a number")
            if not value >= 0:  # also rejects NaN
                raise ValueError(f"fault {key!r} must be >= 0")
            if key == "garbage_len":
                setattr(self, key, max(1, int(value)))
            else:
                setattr(self, key, float(value))


@dataclass
class DirStats:
    packets: int = 0
    raw_bytes: int = 0  # bytes relayed that were not part of a valid packet
    bytes_out: int = 0
    dropped: int = 0
    duplicated: int = 0
    truncated: int = 0
    checksum_corrupted: int = 0
    bitflipped: int = 0
    garbage_bursts: int = 0
    garbage_bytes: int = 0
    delayed: int = 0
    lost_unplugged: int = 0  # bytes read while the other side was absent
    lost_overflow: int = 0  # bytes dropped because the reader did not drain


@dataclass
class Chunk:
    """A unit to relay: a packet (is_packet) or raw bytes, with read times of first/last byte."""

    data: bytes
    is_packet: bool
    t_first: float
    t_last: float


class Framer:
    """Split a byte stream into packets and raw runs, keeping per-byte arrival times.

    Uses the fact-sheet framing rules (§1.1 header + count 3..249, §1.2 checksum). Unlike a
    decoder it loses nothing: bytes that are not a valid packet are returned as raw chunks."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._times: list[float] = []

    def feed(self, data: bytes, now: float) -> list[Chunk]:
        self._buf += data
        self._times += [now] * len(data)
        return self._scan(None)

    def flush_stale(self, now: float) -> list[Chunk]:
        if self._buf and now - self._times[0] > PARTIAL_FLUSH_S:
            return self._scan(now - PARTIAL_FLUSH_S)
        return []

    def reset(self) -> None:
        self._buf.clear()
        self._times.clear()

    def _take(self, n: int, is_packet: bool) -> Chunk:
        c = Chunk(bytes(self._buf[:n]), is_packet, self._times[0], self._times[n - 1])
        del self._buf[:n]
        del self._times[:n]
        return c

    def _scan(self, stale_before: float | None) -> list[Chunk]:
        """Split off what is complete; a partial whose first byte arrived before `stale_before`
        is given up on (its first byte relayed raw, the rest rescanned)."""
        out: list[Chunk] = []
        buf = self._buf
        while buf:
            flush = stale_before is not None and self._times[0] < stale_before
            start = buf.find(HEADER)
            if start < 0:
                keep = 1 if buf[-1] == HEADER[0] and not flush else 0
                if len(buf) > keep:
                    out.append(self._take(len(buf) - keep, False))
                break
            if start > 0:
                out.append(self._take(start, False))
                continue
            if len(buf) < 3:
                if flush:
                    out.append(self._take(len(buf), False))
                break
            count = buf[2]
            if not MIN_COUNT <= count <= MAX_COUNT:
                out.append(self._take(1, False))
                continue
            end = count + 3
            if len(buf) < end:
                if flush:  # a stale partial: relay its first byte raw and rescan
                    out.append(self._take(1, False))
                    continue
                break
            if checksum(buf[3 : end - 2]) == (buf[end - 2] << 8) | buf[end - 1]:
                out.append(self._take(end, True))
            else:
                out.append(self._take(1, False))
        return _merge_raw(out)


def _merge_raw(chunks: list[Chunk]) -> list[Chunk]:
    out: list[Chunk] = []
    for c in chunks:
        if out and not c.is_packet and not out[-1].is_packet:
            p = out[-1]
            out[-1] = Chunk(p.data + c.data, False, p.t_first, c.t_last)
        else:
            out.append(c)
    return out


@dataclass(frozen=True, slots=True)
class Out:
    """What to send for one chunk: bytes after ``delay`` s; ``action`` names the faults applied
    to a packet ("pass" if none; "" for raw bytes and garbage bursts; "drop": nothing to send,
    the packet was dropped)."""

    data: bytes
    delay: float
    action: str = ""


def inject(f: Faults, st: DirStats, rng: random.Random, c: Chunk) -> list[Out]:
    """Apply the faults ``f`` to one chunk (the same seeded draws, in the same order, for any
    caller)."""
    if not c.is_packet:
        st.raw_bytes += len(c.data)
        return [Out(c.data, f.delay)]
    st.packets += 1
    out: list[Out] = []
    data = bytearray(c.data)
    action: list[str] = []
    if f.garbage and rng.random() < f.garbage:
        burst = rng.randbytes(rng.randint(1, f.garbage_len))
        st.garbage_bursts += 1
        st.garbage_bytes += len(burst)
        out.append(Out(burst, f.delay))
        action.append("garbage")
    if f.drop and rng.random() < f.drop:
        st.dropped += 1
        out.append(Out(b"", 0.0, "drop"))
        return out
    if f.checksum and rng.random() < f.checksum:
        data[-1 - rng.randrange(2)] ^= rng.randint(1, 255)
        st.checksum_corrupted += 1
        action.append("checksum")
    if f.bitflip and rng.random() < f.bitflip:
        i = rng.randrange(len(data))
        data[i] ^= 1 << rng.randrange(8)
        st.bitflipped += 1
        action.append("bitflip")
    if f.truncate and rng.random() < f.truncate:
        del data[rng.randint(1, len(data) - 1) :]
        st.truncated += 1
        action.append("truncate")
    delay = f.delay
    if f.delay_p and rng.random() < f.delay_p:
        delay += f.delay_extra
        st.delayed += 1
        action.append("delay")
    copies = 1
    if f.duplicate and rng.random() < f.duplicate:
        copies = 2
        st.duplicated += 1
        action.append("duplicate")
    payload = bytes(data)
    out += [Out(payload, delay, "+".join(action) or "pass")] * copies
    return out


class FaultyDirection:
    """One direction of a faulty line: its framer, faults and counters, and the random source
    (one for both directions of a line, so the draws follow the order the bytes arrive in).
    ``feed`` frames bytes and applies ``inject`` to each chunk, in order; ``flush_stale`` does
    the same for a partial packet held too long. Each returns (chunk, what to send) pairs; the
    caller schedules and logs them."""

    def __init__(self, faults: Faults, rng: random.Random) -> None:
        self.faults = faults
        self.rng = rng
        self.stats = DirStats()
        self.framer = Framer()

    def feed(self, data: bytes, now: float) -> list[tuple[Chunk, Out]]:
        return self._inject(self.framer.feed(data, now))

    def flush_stale(self, now: float) -> list[tuple[Chunk, Out]]:
        return self._inject(self.framer.flush_stale(now))

    def reset(self) -> None:
        self.framer.reset()

    def _inject(self, chunks: list[Chunk]) -> list[tuple[Chunk, Out]]:
        return [(c, o) for c in chunks for o in inject(self.faults, self.stats, self.rng, c)]


__all__ = [
    "PARTIAL_FLUSH_S",
    "Chunk",
    "DirStats",
    "Faults",
    "FaultyDirection",
    "Framer",
    "Out",
    "inject",
]
