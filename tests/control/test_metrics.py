from __future__ import annotations

import math

import pytest

from sim_firmware.lab.metrics import PAPER_TABLE_I, compute_metrics


def test_straight_line() -> None:
    t = [0.1 * k for k in range(101)]
    poses = [(0.03 * k, 0.0, 0.0) for k in range(101)]
    m = compute_metrics(t, poses, [0.5] * 50 + [0.3] + [0.6] * 50)
    assert m.distance == pytest.approx(3.0)
    assert m.time == pytest.approx(10.0)
    assert m.avg_speed == pytest.approx(0.3)
    assert m.smoothness == 0.0 and m.safety == 0.3


def test_quarter_circle_smoothness() -> None:
    """90 deg turn over 100 samples of 0.1 s = 0.9 deg per sample."""
    n = 100
    t = [0.1 * k for k in range(n + 1)]
    poses = [
        (math.sin(k / n * math.pi / 2), 1 - math.cos(k / n * math.pi / 2), k / n * math.pi / 2)
        for k in range(n + 1)
    ]
    m = compute_metrics(t, poses, [1.0] * (n + 1))
    assert m.smoothness == pytest.approx(0.9)
    assert m.distance == pytest.approx(math.pi / 2, rel=1e-3)


def test_smoothness_resampled_at_0_1_s() -> None:
    """At 0.05 s steps the index is still per 0.1 s sample; wrap-around handled."""
    t = [0.05 * k for k in range(201)]
    poses = [
        (0.0, 0.0, math.atan2(math.sin(3.0 + 0.01 * k), math.cos(3.0 + 0.01 * k)))
        for k in range(201)
    ]
    m = compute_metrics(t, poses, [1.0] * 201)
    assert m.smoothness == pytest.approx(math.degrees(0.02))


def test_paper_table() -> None:
    assert PAPER_TABLE_I["safety"][0] == 0.142
    assert PAPER_TABLE_I["distance"][0] / PAPER_TABLE_I["time"][0] == pytest.approx(0.287, abs=1e-3)
