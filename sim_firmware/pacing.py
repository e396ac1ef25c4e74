"""Optional wire-rate pacing: release output no faster than a UART (8N1 = 10 bits/byte, §2.6)."""

from __future__ import annotations

from dataclasses import dataclass, field

BITS_PER_BYTE = 10  # start + 8 data + stop


@dataclass
class UartPacer:
    """Sans-I/O byte pacer. `baud` None or 0 = unpaced. Time is whatever clock the caller uses
    (the transports pass simulated time so a 9600-baud SIP still fits in a 100 ms SIP cycle)."""

    baud: int | None = None
    max_backlog: float = 0.5  # s of line time; beyond it new output is dropped (overrun)
    dropped: int = 0  # bytes dropped because the line could not keep up
    granularity: float = 0.004  # s: release in bursts this long (a USB-serial latency timer),
    # so the select loop wakes ~250 times/s, not once per byte
    _buf: bytearray = field(default_factory=bytearray)
    _credit_time: float = 0.0  # time at which the line becomes idle

    def push(self, data: bytes, now: float) -> None:
        """Queue `data` (whole packets). If the line is slower than the output (e.g. 16 sonar
        per SIP at 2400 baud) a packet that would exceed `max_backlog` is dropped, like a
        controller whose transmit buffer is full; it never queues without bound."""
        if not self._buf:
            self._credit_time = max(self._credit_time, now)
        if self.baud and (len(self._buf) + len(data)) * BITS_PER_BYTE / self.baud > max(
            self.max_backlog, len(data) * BITS_PER_BYTE / self.baud
        ):
            self.dropped += len(data)
            return
        self._buf += data

    def pending(self) -> int:
        return len(self._buf)

    def clear(self) -> None:
        self._buf.clear()

    def pop(self, now: float) -> bytes:
        """Bytes the line has finished sending by `now`."""
        if not self._buf:
            return b""
        if not self.baud:
            out = bytes(self._buf)
            self._buf.clear()
            return out
        per_byte = BITS_PER_BYTE / self.baud
        n = int((now - self._credit_time) / per_byte + 1e-9)
        if n <= 0:
            return b""
        n = min(n, len(self._buf))
        out = bytes(self._buf[:n])
        del self._buf[:n]
        self._credit_time += n * per_byte
        return out

    def next_release(self) -> float | None:
        """When the next byte will be released (None if nothing is queued)."""
        if not self._buf:
            return None
        if not self.baud:
            return self._credit_time
        return self._credit_time + max(BITS_PER_BYTE / self.baud, self.granularity)

    def backlog_seconds(self) -> float:
        return len(self._buf) * BITS_PER_BYTE / self.baud if self.baud else 0.0
