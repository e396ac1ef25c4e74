"""When a goal has been reached, and how sure we are (docs/localization.md, "Goal outcomes").

One rule for the daemon (bridge/modes.py) and the lab harness, so a benchmark scores exactly
what a user is told. The goal ends once the pose *estimate* is within ``approach`` x tolerance
of the goal, or within ``settle`` (the robot keeps closing in until then; the navigator stops
3 cm short). The outcome is ``reached`` only if the estimate's own uncertainty supports it: the
distance plus ``k_sigma`` position standard deviations fits in the tolerance. Otherwise
``reached_uncertain``, carrying the estimated error. The paper widens the acceptance circle
with the distance travelled (Sec. V, Fig. 10); that is opt-in here (``grow_with_path`` > 0) and
the radius in force is always stated.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

Arrival = Literal["reached", "reached_uncertain"]
Cov3 = Sequence[Sequence[float]]  # 3x3 covariance of (x, y, theta), row-major


@dataclass(frozen=True, slots=True)
class ArrivalConfig:
    approach: float = 0.2  # the goal ends when the estimate is this fraction of tolerance away
    settle: float = 0.05  # m, ... or this close (> the navigator's 3 cm stop: a goal always ends)
    k_sigma: float = 3.0  # distance + k_sigma * position sd must fit in the tolerance
    grow_with_path: float = 0.0  # paper Sec. V: radius = max(tol, this x path); 0 = off


def position_sigma(cov: Cov3) -> float:
    """Largest standard deviation of the position: sqrt of the larger eigenvalue of the xy
    block (the worst direction of the error ellipse)."""
    a, b, d = float(cov[0][0]), float(cov[0][1]), float(cov[1][1])
    half_tr = 0.5 * (a + d)
    disc = math.sqrt(max(0.25 * (a - d) ** 2 + b * b, 0.0))
    return math.sqrt(max(half_tr + disc, 0.0))


def acceptance_radius(tolerance: float, travelled: float, cfg: ArrivalConfig) -> float:
    """The radius in force: the tolerance, or the paper's growing circle when opted in."""
    return max(tolerance, cfg.grow_with_path * travelled)


@dataclass(frozen=True, slots=True)
class ArrivalJudgement:
    outcome: Arrival
    distance: float  # m, estimate to goal
    sigma: float  # m, position sd of the estimate (worst direction)
    error_bound: float  # m, distance + k_sigma * sigma: how far off the robot may truly be
    radius: float  # m, acceptance radius in force


def judge_arrival(
    distance: float,
    cov: Cov3 | None,
    tolerance: float,
    travelled: float = 0.0,
    cfg: ArrivalConfig | None = None,
) -> ArrivalJudgement | None:
    """None while the goal is not yet reached by the estimate; else the outcome. With no
    covariance (a navigator that carries none) the uncertainty is unknown: never ``reached``."""
    cfg = cfg or ArrivalConfig()
    radius = acceptance_radius(tolerance, travelled, cfg)
    grown = radius > tolerance
    if distance > (radius if grown else max(cfg.approach * tolerance, cfg.settle)):
        return None
    sigma = position_sigma(cov) if cov is not None else math.inf
    bound = distance + cfg.k_sigma * sigma
    outcome: Arrival = "reached" if bound <= radius else "reached_uncertain"
    return ArrivalJudgement(outcome, distance, sigma, bound, radius)
