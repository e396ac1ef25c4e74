"""Sec. IV-A numeric check: fusing redundant noisy corridor controllers (same objective) with
the DIF gives a smaller spread of the angular-speed error than any one controller alone."""

from __future__ import annotations

import math

import numpy as np

from control.controllers import CorridorGains, corridor_law
from control.dif import InformationFilter

G = CorridorGains()
SIGMA_PHI = (0.05, 0.08, 0.12)  # rad, per-controller sensor noise (redundant sensors)
SIGMA_X = (0.03, 0.05, 0.08)  # m


def _run(use: tuple[int, ...], seed: int) -> float:
    """Closed loop on eq. 2 with a first-order speed loop; returns std of w_d - w_cmd."""
    rng = np.random.default_rng(seed)
    dif = InformationFilter(len(use))
    xt, phi, w_act, dt = 0.3, 0.3, 0.0, 0.1
    errs = []
    for _ in range(1500):
        w_d, _ = corridor_law(phi, xt, G)  # ideal command (true state)
        ws, covs = [], []
        for i in use:
            wi, _ = corridor_law(
                phi + rng.normal(0, SIGMA_PHI[i]), xt + rng.normal(0, SIGMA_X[i]), G
            )
            ws.append(wi)
            covs.append(SIGMA_PHI[i] ** 2 + (G.k2 / G.a2 * G.u * SIGMA_X[i]) ** 2)
        w_cmd = dif.step(ws, covs, [True] * len(use))
        errs.append(w_d - w_cmd)
        w_act += (w_cmd - w_act) * min(dt / 0.2, 1.0)
        xt += G.u * math.sin(phi) * dt
        phi += w_act * dt
    return float(np.std(errs[100:]))


def test_fused_w_error_spread_below_each_controller() -> None:
    for seed in (0, 1, 2):
        alone = [_run((i,), seed) for i in range(3)]
        fused = _run((0, 1, 2), seed)
        assert fused < min(alone), (fused, alone)
