"""``faulty://<url>?drop=0.1&bitflip=0.01&fault_seed=3``: seeded line faults around any port
(the idea of pyserial's ``spy://``, which wraps a port to log it). ``<url>`` is any pyserial
URL or device path (``faulty://sim://office?seed=1&drop=0.1``, ``faulty:///dev/ttyUSB0?...``).

Fault keys (probabilities per packet; the model of sim_firmware/linefaults.py, the same as
linetap's): ``drop``, ``duplicate``, ``truncate``, ``checksum``, ``bitflip`` (alias ``flip``),
``garbage``, ``garbage_len``, ``delay``, ``delay_p``, ``delay_extra``; ``fault_seed`` (0) seeds
them and ``dir`` (``r2h`` robot->host, ``h2r``, or ``both``, the default) says which way they
apply. Every other query key is left to the inner URL. Delayed bytes are held back and released
in order by later reads (and ``in_waiting``).
"""

from __future__ import annotations

import random
import time
import urllib.parse
from typing import Any

import serial
from serial.serialutil import PortNotOpenError, SerialBase, SerialException

from ..linefaults import DirStats, Faults, FaultyDirection

FAULT_KEYS = {f for f in Faults.__dataclass_fields__} | {"flip"}
OWN_KEYS = FAULT_KEYS | {"fault_seed", "dir"}


def parse_faulty_url(url: str) -> tuple[str, dict[str, str]]:
    """(inner URL, fault options) of a ``faulty://`` URL."""
    if not url.lower().startswith("faulty://"):
        raise SerialException(f"expected a faulty:// URL, got {url!r}")
    inner = url[len("faulty://") :]
    base, _, query = inner.partition("?")
    own: dict[str, str] = {}
    rest: list[tuple[str, str]] = []
    for k, v in urllib.parse.parse_qsl(query, keep_blank_values=True):
        if k in OWN_KEYS:
            own[k] = v
        else:
            rest.append((k, v))
    if not base:
        raise SerialException("faulty://: no inner port")
    inner_url = base + ("?" + urllib.parse.urlencode(rest) if rest else "")
    return inner_url, own


class Serial(SerialBase):
    """The inner port, with faults applied to both directions at packet granularity."""

    is_open: bool

    def open(self) -> None:
        if self._port is None:
            raise SerialException("port must be configured before it can be used")
        if self.is_open:
            raise SerialException("port already open")
        inner_url, opts = parse_faulty_url(str(self._port))
        faults = Faults()
        try:
            faults.update(
                {
                    ("bitflip" if k == "flip" else k): float(v)
                    for k, v in opts.items()
                    if k in FAULT_KEYS
                }
            )
            seed = int(opts.get("fault_seed", "0"))
        except ValueError as e:
            raise SerialException(f"faulty://: {e}") from e
        way = opts.get("dir", "both")
        if way not in ("r2h", "h2r", "both"):
            raise SerialException(f"faulty://: dir must be r2h, h2r or both, not {way!r}")
        none = Faults()
        rng = random.Random(seed)
        self._lines = {
            "r2h": FaultyDirection(faults if way in ("r2h", "both") else none, rng),
            "h2r": FaultyDirection(faults if way in ("h2r", "both") else none, rng),
        }
        self.faults = {d: ln.faults for d, ln in self._lines.items()}
        self.stats: dict[str, DirStats] = {d: ln.stats for d, ln in self._lines.items()}
        self._held: list[tuple[float, bytes]] = []  # (release time, bytes) robot->host, in order
        self.inner = serial.serial_for_url(
            inner_url, baudrate=self._baudrate, timeout=0, write_timeout=self._write_timeout
        )
        self.is_open = True

    def _reconfigure_port(self, *args: Any, **kwargs: Any) -> None:
        if getattr(self, "inner", None) is not None and self.is_open:
            self.inner.baudrate = self._baudrate

    def close(self) -> None:
        if self.is_open:
            self.is_open = False
            self.inner.close()

    def fileno(self) -> int:
        if not self.is_open:
            raise PortNotOpenError()
        return int(self.inner.fileno())

    def _faulted(self, d: str, data: bytes, now: float) -> list[tuple[float, bytes]]:
        line = self._lines[d]
        sent = (line.feed(data, now) if data else []) + line.flush_stale(now)
        return [(now + o.delay, o.data) for _, o in sent if o.data]

    def _pump(self) -> None:
        now = time.monotonic()
        data = self.inner.read(max(1, self.inner.in_waiting))
        self._held += self._faulted("r2h", data, now)
        self._held.sort(key=lambda h: h[0])  # stable: equal release times keep their order

    def _ready(self) -> bytes:
        now = time.monotonic()
        n = 0
        while n < len(self._held) and self._held[n][0] <= now:
            n += 1
        out = b"".join(d for _, d in self._held[:n])
        del self._held[:n]
        return out

    @property
    def in_waiting(self) -> int:
        if not self.is_open:
            raise PortNotOpenError()
        self._pump()
        now = time.monotonic()
        return sum(len(d) for t, d in self._held if t <= now)

    def read(self, size: int = 1) -> bytes:
        if not self.is_open:
            raise PortNotOpenError()
        self._pump()
        data = self._ready()
        if len(data) > size:  # keep the rest for the next read, at the front
            self._held.insert(0, (0.0, data[size:]))
            data = data[:size]
        return data

    def write(self, data: bytes | bytearray | memoryview) -> int:
        if not self.is_open:
            raise PortNotOpenError()
        b = bytes(data)
        now = time.monotonic()
        for _, chunk in self._faulted("h2r", b, now):  # host->robot delays are not modelled
            self.inner.write(chunk)
        return len(b)

    def reset_input_buffer(self) -> None:
        if self.is_open:
            self.inner.reset_input_buffer()
            self._held.clear()
            self._lines["r2h"].reset()

    def reset_output_buffer(self) -> None:
        if self.is_open:
            self.inner.reset_output_buffer()

    def flush(self) -> None:
        if self.is_open:
            self.inner.flush()


__all__ = ["Serial", "parse_faulty_url"]
