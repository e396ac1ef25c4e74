"""Scalar decentralized information filter (paper Sec. II-A, docs/control-design.md §1.6).

One DIF fuses u, another w. Controller i "measures" the command z_i with variance R_i:
local filter i: i_i = S_i z_i / R_i, I_i = S_i / R_i (R_i = inf or S_i = 0 -> no information);
global filter: Y = Y(k|k-1) + sum I_i, y^ = y^(k|k-1) + sum i_i; output x = y^/Y.
Optional prediction (random-walk command, variance q per step): Y(k|k-1) = 1/(1/Y + q),
y^(k|k-1) = Y(k|k-1) x(k-1). q = inf (default) gives the memoryless weighted mean.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(slots=True)
class LocalFilter:
    """Local information filter: its contribution and the global estimate fed back (Fig. 1)."""

    i: float = 0.0  # information vector contribution
    info: float = 0.0  # information (matrix) contribution I_i
    y_hat: float = 0.0  # global state information vector, fed back
    Y: float = 0.0  # global information, fed back

    def assimilate(self, z: float, cov: float, active: bool) -> None:
        if not active or not math.isfinite(cov) or cov <= 0.0 or not math.isfinite(z):
            self.i = self.info = 0.0
        else:
            self.info = 1.0 / cov
            self.i = z * self.info


class InformationFilter:
    """Global information filter over ``n`` local filters."""

    def __init__(self, n: int, q: float = math.inf, fallback: float = 0.0) -> None:
        self.locals = [LocalFilter() for _ in range(n)]
        self.q = q
        self.fallback = fallback
        self.reset()

    def reset(self) -> None:
        self.Y = 0.0  # "straightforward initialisation" (Sec. II-A)
        self.y_hat = 0.0
        self.x = self.fallback
        for lf in self.locals:
            lf.i = lf.info = lf.y_hat = lf.Y = 0.0

    def predict(self) -> tuple[float, float]:
        """(y^(k|k-1), Y(k|k-1)); zero information when q = inf."""
        if math.isinf(self.q) or self.Y <= 0.0:
            return 0.0, 0.0
        yp = 1.0 / (1.0 / self.Y + self.q)
        return yp * self.x, yp

    def step(self, z: Sequence[float], cov: Sequence[float], active: Sequence[bool]) -> float:
        yh, Y = self.predict()
        for lf, zi, ri, si in zip(self.locals, z, cov, active, strict=True):
            lf.assimilate(zi, ri, si)
            yh += lf.i
            Y += lf.info
        self.y_hat, self.Y = yh, Y
        for lf in self.locals:  # global -> local feedback
            lf.y_hat, lf.Y = yh, Y
        self.x = yh / Y if Y > 0.0 else self.fallback  # guard: no information -> fallback
        return self.x

    @property
    def variance(self) -> float:
        """Fused variance 1/Y (<= min R_i of the active sources)."""
        return 1.0 / self.Y if self.Y > 0.0 else math.inf
