"""Parts of a navigator step's diagnostics (plain data, no numpy, so the Zenoh message side can
import it cheaply). ``ControllerDiag``: one behaviour's part, its command, the fuzzy covariances
it was fused with, whether it was active and in its context, and its Lyapunov energy.
``HeadingFixState``: what the heading corrections stand on. The one definition of these fields:
the daemon's ``<p>/nav`` messages (bridge/messages.py ``ControllerMsg``, ``LocalizationMsg``)
are derived from these dataclasses."""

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


@dataclass(slots=True)
class HeadingFixState:
    """``control.localization.HeadingCorrector.state`` (docs/localization.md, "Clutter")."""

    references: int  # building directions learned (what the fixes are against)
    share: float  # running share of wall fits along a reference (building evidence)
    paused: bool  # fixes paused: the share is under fix_share (walls every way, clutter)
    rejected: int  # fixes and scale runs the guards refused so far


__all__ = ["ControllerDiag", "HeadingFixState"]
