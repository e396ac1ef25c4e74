"""Sonar reporting schedule of the emulated firmware (§4.1 "Sonar firing").

* ``all``: every sonar in every SIP, like MobileSim (default).
* ``firmware``: like a real ARCOS controller: each bank fires one disc every `firing_period`
  (ARIA's documented default SonarCycle 40 ms) in polling order, and a SIP carries only the
  readings new since the previous SIP (about 2-5 per SIP at 100 ms; §4.1 is an inference, so
  tests must not rely on exact counts). Front bank 0-7 and rear bank 8-15 fire simultaneously.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

SonarScheduleName = Literal["all", "firmware"]


def default_banks(n: int) -> tuple[tuple[int, ...], ...]:
    """Banks of 8 discs in disc order (§6.3: 0-7 front, 8-15 rear, 16+ upper rings)."""
    return tuple(tuple(range(i, min(i + 8, n))) for i in range(0, n, 8))


@dataclass
class FiringSchedule:
    """Firing clock for the ``firmware`` mode. Sans-I/O: `due(now)` lists firing instants."""

    banks: Sequence[Sequence[int]]
    firing_period: float = 0.04
    next_time: float = 0.0
    _cursor: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._cursor = [0] * len(self.banks)

    def restart(self, now: float) -> None:
        self.next_time = now + self.firing_period
        self._cursor = [0] * len(self.banks)

    def due(self, now: float) -> list[tuple[float, list[int]]]:
        """Firing instants up to `now`, each with the discs that fire then (one per bank)."""
        out: list[tuple[float, list[int]]] = []
        while self.next_time <= now + 1e-12:
            discs = []
            for b, bank in enumerate(self.banks):
                if bank:
                    discs.append(bank[self._cursor[b] % len(bank)])
                    self._cursor[b] += 1
            out.append((self.next_time, discs))
            self.next_time += self.firing_period
        return out
