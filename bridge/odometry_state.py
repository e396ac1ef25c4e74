"""The robot's learned odometry errors, kept across restarts (``<state dir>/odometry.json``).

A Pioneer's systematic odometry errors (wheelbase, heading drift per metre, wheel scale) belong
to the robot, not to a run. The pose estimate learns them while it drives
(``control.localization.HeadingCorrector.learned``); after every goal the daemon writes what it
has learned here, and a daemon that starts finds it and starts calibrated (docs/localization.md,
"Learned odometry"). Same directory and atomic write as the e-stop state (bridge/estop_state.py).

The file also records the ``[nav]`` calibration it was learned from (``rotation_factor``,
``drift_rate``, ``distance_factor``). If the config's values differ (the robot was calibrated
again by hand) the config wins and learning starts over from it. A missing file is a first
start; an unreadable or invalid one is logged and ignored (the config's values are used and
the next goal's end rewrites it): a bad file never stops the daemon.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from control.localization import HeadingFixConfig, OdometryCalibration

from .estop_state import write_atomic
from .messages import OdometryCalibrationMsg, OdometryInfo

log = logging.getLogger(__name__)

STATE_FILE = "odometry.json"


class _Base(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    rotation_factor: float | None
    drift_rate: float | None
    distance_factor: float | None


class _Learned(OdometryCalibrationMsg):
    """The message's fields, bounded: a value outside them is no real robot's."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    rotation_factor: float = Field(ge=0.9, le=1.1)
    drift_rate: float = Field(ge=-0.1, le=0.1)  # rad/m
    distance_factor: float = Field(ge=0.9, le=1.1)
    rot_sigma: float = Field(gt=0.0, le=0.1)
    drift_sigma: float = Field(gt=0.0, le=0.1)
    scale_sigma: float = Field(gt=0.0, le=0.1)


class OdometryFile(BaseModel):
    """The file's content (version 1)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    version: int = Field(1, ge=1, le=1)
    base: _Base
    learned: _Learned


def _first_line(e: Exception) -> str:
    return (str(e).splitlines() or [type(e).__name__])[0]


def _base(cfg: HeadingFixConfig) -> _Base:
    return _Base(
        rotation_factor=cfg.rotation_factor,
        drift_rate=cfg.drift_rate,
        distance_factor=cfg.distance_factor,
    )


class OdometryStore:
    """Where one daemon keeps its learned odometry (``directory`` None: not kept)."""

    def __init__(self, directory: Path | None) -> None:
        self.path = directory / STATE_FILE if directory is not None else None
        self.loaded: OdometryCalibration | None = None

    def info(self, cfg: HeadingFixConfig, learned: OdometryCalibration | None) -> OdometryInfo:
        """The calibration ``cfg`` (what ``load`` returned) carries, where it came from, and
        ``learned`` (the navigator's, None without one), for ``<p>/info``."""
        factors = (cfg.rotation_factor, cfg.drift_rate, cfg.distance_factor)
        source: Literal["none", "config", "learned"] = (
            "learned"
            if self.loaded is not None
            else "none"
            if factors == (None, None, None)
            else "config"
        )
        return OdometryInfo(
            source=source,
            file=str(self.path) if self.path is not None else None,
            rotation_factor=cfg.rotation_factor,
            drift_rate=cfg.drift_rate,
            distance_factor=cfg.distance_factor,
            learned=None
            if learned is None
            else OdometryCalibrationMsg.model_validate(learned, from_attributes=True),
        )

    def load(self, cfg: HeadingFixConfig) -> HeadingFixConfig:
        """``cfg`` with the learned calibration of the file, if it holds one learned from
        ``cfg``'s own calibration; else ``cfg`` unchanged (the reason logged)."""
        path = self.path
        if path is None or not path.exists():
            return cfg
        try:
            data = OdometryFile.model_validate(json.loads(path.read_text(encoding="utf-8")))
        except (OSError, ValueError, ValidationError) as e:
            log.warning("%s ignored (unreadable or invalid: %s)", path, _first_line(e))
            return cfg
        if data.base != _base(cfg):
            log.info("%s ignored: learned from another [nav] calibration", path)
            return cfg
        self.loaded = cal = OdometryCalibration(**data.learned.model_dump())
        log.info(
            "odometry calibration from %s: rotation %.4f, drift %.3f deg/m, distance %.4f",
            path,
            cal.rotation_factor,
            math.degrees(cal.drift_rate),
            cal.distance_factor,
        )
        return cal.config(cfg)

    def save(self, base: HeadingFixConfig, learned: OdometryCalibration) -> None:
        """Write ``learned`` (from the navigator; ``base``: the config before ``load``).
        A failed write is logged, never raised: the daemon drives on."""
        if self.path is None:
            return
        try:
            data = OdometryFile(
                version=1,
                base=_base(base),
                learned=_Learned.model_validate(learned, from_attributes=True),
            )
        except ValidationError as e:  # far outside any real robot: keep the old file
            log.warning("learned odometry not kept (implausible: %s)", _first_line(e))
            return
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(self.path, data.model_dump_json(indent=2) + "\n")
        except OSError as e:
            log.warning("learned odometry not kept (%s: %s)", self.path, e)
