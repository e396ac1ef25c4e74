"""Drift-free fixed-rate schedule, phase-locked to SIP arrival.

Ticks fall on ``origin + k * period`` (absolute targets, so processing time never accumulates as
drift). Each SIP arrival nudges ``origin`` so ticks land ``lead`` seconds after the SIP (sensor to
command latency stays small). A tick that starts more than one period late is an overrun; the
missed slots are skipped, not replayed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class Schedule:
    period: float
    origin: float = 0.0
    lead: float = 0.0  # desired delay from SIP arrival to tick
    gain: float = 0.25  # fraction of the phase error corrected per SIP
    k: int = 0
    overruns: int = 0

    def next_tick(self) -> float:
        return self.origin + self.k * self.period

    def advance(self, now: float) -> float:
        """Called after a tick ran; returns the next target time (counting overruns)."""
        self.k += 1
        target = self.next_tick()
        if now > target + self.period:
            self.overruns += 1
            self.k = math.ceil((now - self.origin) / self.period)  # next slot in the future
            target = self.next_tick()
        return target

    def resync(self, now: float) -> None:
        """Skip the slots already past without counting them: work that is not the loop's
        (the set-up after a (re)connect) is not a missed tick."""
        self.k = max(self.k, math.ceil((now - self.origin) / self.period))

    def align(self, sip_time: float) -> None:
        """Phase-lock: move ticks towards ``sip_time + lead`` (modulo the period)."""
        target = self.next_tick()
        err = (sip_time + self.lead - target + self.period / 2) % self.period - self.period / 2
        self.origin += self.gain * err
