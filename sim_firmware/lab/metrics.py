"""Table I performance indexes exactly as paper Sec. V defines them (docs/control-design.md §1.8).

safety = min sonar reading over the run; average linear speed = travelled distance / elapsed
time; smoothness = mean |theta_k - theta_{k-1}| per 0.1 s sample, degrees; travelled distance;
elapsed time. Plus collisions and success (not in the paper).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

from protocol.angles import wrap_angle as _wrap

# Table I of the paper: (obtained, ideal), SI units except smoothness in degrees.
PAPER_TABLE_I: dict[str, tuple[float, float]] = {
    "safety": (0.142, 0.500),  # m
    "avg_speed": (0.287, 0.300),  # m/s
    "smoothness": (0.99, 0.31),  # deg per 0.1 s sample
    "distance": (18.11, 17.50),  # m
    "time": (63.20, 58.33),  # s
}
# Direction of "better" for each index.
HIGHER_IS_BETTER = {
    "safety": True,
    "avg_speed": True,
    "smoothness": False,
    "distance": False,
    "time": False,
}


@dataclass(frozen=True, slots=True)
class RunMetrics:
    safety: float  # m
    avg_speed: float  # m/s
    smoothness: float  # deg
    distance: float  # m
    time: float  # s
    collisions: int = 0
    success: bool = False
    final_goal_distance: float = math.nan

    def as_dict(self) -> dict[str, float | int | bool]:
        return asdict(self)


def compute_metrics(
    times: Sequence[float],
    poses: Sequence[tuple[float, float, float]],
    min_ranges: Sequence[float],
    *,
    collisions: int = 0,
    success: bool = False,
    final_goal_distance: float = math.nan,
    sample_period: float = 0.1,
) -> RunMetrics:
    """Indexes of a run sampled at ``times`` (s) with poses (x, y, theta) and per-step min sonar.

    Smoothness resamples theta every ``sample_period`` seconds (the paper's 0.1 s, §1.8).
    """
    if len(times) != len(poses):
        raise ValueError("times and poses differ in length")
    n = len(poses)
    dist = 0.0
    for k in range(1, n):
        dist += math.hypot(poses[k][0] - poses[k - 1][0], poses[k][1] - poses[k - 1][1])
    elapsed = times[-1] - times[0] if n else 0.0
    # theta resampled on the sample_period grid: one |dtheta| per tick (first sample in a tick)
    dth: list[float] = []
    if n >= 2:
        prev, tick = poses[0][2], 0
        for k in range(1, n):
            kt = math.floor((times[k] - times[0]) / sample_period + 1e-6)
            if kt > tick:
                dth.append(abs(_wrap(poses[k][2] - prev)))
                prev, tick = poses[k][2], kt
    smooth = math.degrees(sum(dth) / len(dth)) if dth else 0.0
    return RunMetrics(
        safety=min(min_ranges) if len(min_ranges) else math.inf,
        avg_speed=dist / elapsed if elapsed > 0 else 0.0,
        smoothness=smooth,
        distance=dist,
        time=elapsed,
        collisions=collisions,
        success=success,
        final_goal_distance=final_goal_distance,
    )
