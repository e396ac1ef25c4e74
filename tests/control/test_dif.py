from __future__ import annotations

import math

import numpy as np
import pytest

from control.dif import InformationFilter


def fuse(z: list[float], cov: list[float]) -> tuple[float, float]:
    """One step of a fresh filter, every source active: (weighted mean, fused variance)."""
    f = InformationFilter(len(z))
    x = f.step(z, cov, [True] * len(z))
    return x, f.variance


def test_weighted_mean_and_fused_variance() -> None:
    z, r = [1.0, 2.0, 4.0], [0.5, 1.0, 2.0]
    x, var = fuse(z, r)
    w = [1 / v for v in r]
    assert x == pytest.approx(sum(a * b for a, b in zip(w, z, strict=True)) / sum(w))
    assert var == pytest.approx(1 / sum(w))
    assert var <= min(r)


def test_closer_to_lowest_covariance() -> None:
    x, _ = fuse([0.0, 1.0], [1e-2, 1e2])
    assert x < 1e-3


def test_infinite_covariance_and_inactive_give_no_information() -> None:
    f = InformationFilter(3)
    a = f.step([1.0, 5.0, 9.0], [1.0, math.inf, 1.0], [True, True, False])
    assert a == pytest.approx(1.0)
    assert f.locals[1].info == 0.0 and f.locals[2].i == 0.0
    assert f.locals[0].Y == f.Y  # global estimate fed back to the locals


def test_no_information_falls_back() -> None:
    f = InformationFilter(2, fallback=0.0)
    assert f.step([1.0, 2.0], [math.inf, math.inf], [True, True]) == 0.0
    assert f.variance == math.inf


def test_prediction_step_low_passes() -> None:
    """Finite q: the previous estimate enters with Y(k|k-1) = 1/(1/Y + q)."""
    f = InformationFilter(1, q=0.5)
    f.step([0.0], [1.0], [True])  # x = 0, Y = 1
    x = f.step([1.0], [1.0], [True])
    yp = 1.0 / (1.0 + 0.5)
    assert x == pytest.approx(1.0 / (yp + 1.0))
    # step response converges to the input, memoryless filter jumps at once
    for _ in range(50):
        x = f.step([1.0], [1.0], [True])
    assert x == pytest.approx(1.0, abs=1e-6)
    g = InformationFilter(1)
    g.step([0.0], [1.0], [True])
    assert g.step([1.0], [1.0], [True]) == 1.0


def test_fused_spread_smaller_than_each_source() -> None:
    """Static version of Sec. IV-A: unbiased noisy sources, DIF spread < best source."""
    rng = np.random.default_rng(1)
    sig = np.array([0.1, 0.2, 0.3])
    samples = rng.normal(0.0, sig, size=(5000, 3))
    fused = [fuse(list(s), list(sig**2))[0] for s in samples]
    assert np.std(fused) < sig.min() * 0.95
