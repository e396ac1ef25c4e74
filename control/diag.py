"""One behaviour's part in a navigator step (plain data, no numpy, so the Zenoh message side can
import it cheaply): its command, the fuzzy covariances it was fused with, whether it was active and
in its context, and its Lyapunov energy. The one definition of these fields: the daemon's
``<p>/nav`` message (bridge/messages.py ``ControllerMsg``) is derived from this dataclass."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(slots=True)
class ControllerDiag:
    u: float  # m/s
    w: float  # rad/s
    covariance_u: float
    covariance_w: float
    active: bool
    in_context: bool
    energy: float


__all__ = ["ControllerDiag"]
