"""Full sonar ring from SIPs that report a few readings each (docs/protocol.md §4, NUMREADINGS)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np


@dataclass
class SonarRing:
    count: int
    max_range: float
    ranges: np.ndarray = field(init=False)
    stamps: np.ndarray = field(init=False)  # time each reading was last updated (-inf = never)

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.ranges = np.full(self.count, self.max_range)
        self.stamps = np.full(self.count, -math.inf)

    def update(self, readings: Mapping[int, float], t: float) -> None:
        for i, r in readings.items():
            if 0 <= i < self.count:
                self.ranges[i] = min(float(r), self.max_range)
                self.stamps[i] = t
