"""The wheelbase (rotation-scale) calibration from a spin in place (docs/localization.md,
"Calibrating the turns").

A robot that spins in place on the spot sees, one *true* turn later, exactly what it saw before:
same position, same heading, same walls. Odometry reports that turn as ``2 pi * factor``,
where ``factor`` is the rotation-scale error (a wheelbase 2 % off reports 2 % more or less
rotation, on every turn of every run). So each disc's ranges, as a function of the odometric
heading, repeat with the period ``2 pi * factor``; the period that best overlays the spin's
readings on themselves is the factor. No wall has to be straight or near: any static
surroundings with structure within the sonar's range will do, under every beam model (the
same disc is compared with itself, so its lobe, its place on the ring and its firing time
cancel).

Pure: headings and ranges in, the estimate out. The daemon (``pioneer-bridge calibrate``) and
the lab record the spin; ``NavigatorConfig.rotation_factor`` takes the result.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class CalibrationError(ValueError):
    """The spin cannot give a factor (too short, no structure in range, no clear minimum)."""


@dataclass(frozen=True, slots=True)
class SpinConfig:
    search: tuple[float, float] = (0.9, 1.1)  # factors considered (a 10 % wheelbase error)
    min_turns: float = 1.3  # odometric turns needed: one to compare against, 0.3 to compare
    coarse: int = 401  # candidate periods over ``search``
    fine: int = 201  # refinement around the best coarse one
    clip: float = 0.3  # m: a range difference counts at most this much (dropouts, echoes)
    max_range: float = 4.95  # m: readings at or beyond carry no echo (excluded when both are)
    min_rms_gain: float = 1.3  # the minimum's residual must be this much below the median's
    max_back: float = 0.05  # rad: a heading this far below the highest so far is a reversal


@dataclass(frozen=True, slots=True)
class SpinCalibration:
    factor: float  # odometric rotation / true rotation
    turns: float  # odometric turns recorded
    samples: int  # sweeps compared at the minimum
    residual: float  # m, RMS (clipped) range difference at the minimum
    contrast: float  # median residual over the search / residual at the minimum

    @property
    def wheelbase_error(self) -> float:
        """Relative error of the wheelbase the odometry assumes (factor - 1)."""
        return self.factor - 1.0


def spin_rotation_factor(
    headings: Sequence[float] | FloatArray,
    ranges: Sequence[Sequence[float]] | FloatArray,
    config: SpinConfig | None = None,
) -> SpinCalibration:
    """The rotation factor from a spin in place: ``headings`` (rad, odometric, *unwrapped*,
    one per sweep, in one direction; sweeps that do not advance it are skipped) and
    ``ranges`` (m, one row of every disc per sweep)."""
    cfg = config or SpinConfig()
    th = np.asarray(headings, dtype=np.float64)
    rs = np.asarray(ranges, dtype=np.float64)
    if th.ndim != 1 or rs.ndim != 2 or rs.shape[0] != th.shape[0]:
        raise CalibrationError(
            f"need one heading per sweep and one row of ranges per sweep, got {th.shape} "
            f"headings and {rs.shape} ranges"
        )
    if th.size < 3:
        raise CalibrationError(f"{th.size} sweeps: the robot did not turn")
    if th[-1] < th[0]:  # a clockwise spin: the same periods, mirrored
        th = -th
    th = th - th[0]
    high = np.maximum.accumulate(th)
    if np.any(high - th > cfg.max_back):
        raise CalibrationError("the heading went back during the spin (spin in one direction)")
    keep = np.r_[True, th[1:] > high[:-1]]
    th, rs = th[keep], rs[keep]  # sweeps that repeat a heading (speeding up) are not compared
    if th.size < 3:
        raise CalibrationError(f"{th.size} sweeps with a new heading: the robot did not turn")
    turns = float(th[-1] / (2.0 * math.pi))
    if turns < cfg.min_turns:
        raise CalibrationError(f"spin of {turns:.2f} turns; need at least {cfg.min_turns:g}")
    echo = rs < cfg.max_range

    def cost(period: float) -> tuple[float, int]:
        m = th + period <= th[-1]
        n = int(m.sum())
        if n < 10:
            return math.inf, n
        later = np.empty((n, rs.shape[1]))
        later_echo = np.empty((n, rs.shape[1]), dtype=bool)
        for i in range(rs.shape[1]):  # disc i one candidate turn later (linear interpolation)
            later[:, i] = np.interp(th[m] + period, th, rs[:, i])
            later_echo[:, i] = np.interp(th[m] + period, th, echo[:, i].astype(float)) > 0.5
        use = echo[m] | later_echo  # both without an echo: no evidence
        if not use.any():
            return math.inf, n
        d = np.minimum(np.abs(later - rs[m]), cfg.clip)[use]
        return float(np.sqrt(np.mean(d * d))), n

    lo, hi = cfg.search
    periods = np.linspace(2.0 * math.pi * lo, 2.0 * math.pi * hi, cfg.coarse)
    costs = np.array([cost(p)[0] for p in periods])
    if not np.isfinite(costs).any():
        raise CalibrationError("no echo in range during the spin: nothing to compare")
    j = int(np.nanargmin(costs))
    a, b = periods[max(j - 2, 0)], periods[min(j + 2, periods.size - 1)]
    fine = np.linspace(a, b, cfg.fine)
    fine_costs = [cost(p) for p in fine]
    k = min(range(len(fine)), key=lambda i: fine_costs[i][0])
    best, n = fine_costs[k]
    finite = costs[np.isfinite(costs)]
    contrast = float(np.median(finite) / best) if best > 0.0 else math.inf
    if contrast < cfg.min_rms_gain:
        raise CalibrationError(
            f"no clear period (residual {best:.3f} m, {contrast:.1f}x below the median): "
            "spin where walls or objects are within range"
        )
    if j in (0, periods.size - 1):
        raise CalibrationError(
            f"the best factor lies at the search's edge ({periods[j] / (2 * math.pi):.3f}): "
            "the spin is not in place, or the wheelbase is more than 10 % off"
        )
    return SpinCalibration(
        factor=float(fine[k] / (2.0 * math.pi)),
        turns=turns,
        samples=n,
        residual=best,
        contrast=contrast,
    )
