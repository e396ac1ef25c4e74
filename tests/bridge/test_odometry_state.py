"""The learned odometry file (bridge/odometry_state.py): kept after a goal, found at start,
and a bad or foreign file never stops the daemon."""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

import pytest

from bridge.config import load_config
from bridge.loop import Daemon
from bridge.odometry_state import STATE_FILE, OdometryFile, OdometryStore
from control.localization import HeadingFixConfig, OdometryCalibration

from .inproc import run_inproc
from .test_outcomes import K, _ended

CAL = OdometryCalibration(1.012, math.radians(0.2), 0.994, 0.004, math.radians(0.05), 0.003)


def test_a_kept_calibration_is_found_by_the_next_start(tmp_path: Path) -> None:
    OdometryStore(tmp_path).save(HeadingFixConfig(), CAL)
    store = OdometryStore(tmp_path)
    cfg = store.load(HeadingFixConfig())
    assert store.loaded == CAL
    got = (cfg.rotation_factor, cfg.drift_rate, cfg.distance_factor)
    assert got == (1.012, CAL.drift_rate, 0.994)
    assert (cfg.rot_sigma_calibrated, cfg.scale_sigma_calibrated) == (0.004, 0.003)


def test_a_bad_file_is_ignored_and_the_config_kept(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    base = HeadingFixConfig()
    for text in ("{not json", json.dumps({"version": 1, "base": {}, "learned": {}}), ""):
        (tmp_path / STATE_FILE).write_text(text)
        store = OdometryStore(tmp_path)
        with caplog.at_level(logging.WARNING, logger="bridge.odometry_state"):
            assert store.load(base) == base and store.loaded is None
        assert "ignored (unreadable or invalid" in caplog.text
        caplog.clear()


def test_a_file_learned_from_another_calibration_is_ignored(tmp_path: Path) -> None:
    OdometryStore(tmp_path).save(HeadingFixConfig(), CAL)
    spun = HeadingFixConfig(rotation_factor=1.01)  # calibrated again by hand since
    store = OdometryStore(tmp_path)
    assert store.load(spun) == spun and store.loaded is None


def test_an_implausible_calibration_is_not_kept(tmp_path: Path) -> None:
    store = OdometryStore(tmp_path)
    store.save(HeadingFixConfig(), CAL)
    before = (tmp_path / STATE_FILE).read_text()
    store.save(HeadingFixConfig(), OdometryCalibration(1.3, 0.0, 1.0, 0.01, 0.001, 0.01))
    assert (tmp_path / STATE_FILE).read_text() == before


def test_the_daemon_keeps_what_it_learned_after_a_goal(tmp_path: Path) -> None:
    url = f"sim://corridor?seed=1&tcp=1&time_scale={K:g}"
    state = {"state": {"dir": str(tmp_path)}}
    with run_inproc(url, scale=K, cli=state) as ip:
        path = tmp_path / STATE_FILE
        assert not path.exists()
        odo = ip.w.info().odometry
        assert odo is not None and (odo.source, odo.file) == ("none", str(path))
        rep = ip.w.goal(3.0, 0.0)
        assert rep.accepted
        _ended(ip.w, rep.id)
        ip.w.wait_for(lambda w: path.exists(), 5.0, "odometry.json written")
        odo = ip.w.info().odometry  # <p>/info states what the robot has learned so far
        assert odo is not None and odo.learned is not None and odo.rotation_factor is None
        assert 0.9 < odo.learned.rotation_factor < 1.1 and odo.learned.rot_sigma > 0.0
    kept = OdometryFile.model_validate_json(path.read_text())
    assert kept.base.rotation_factor is None  # learned from the uncalibrated config
    # the next start begins from it
    d = Daemon(load_config(environ={}, cli={"robot": {"port": url}, **state}))
    hf = d.nav_config.heading_fix
    assert d.odometry_store.loaded is not None
    assert hf.rotation_factor == kept.learned.rotation_factor
    assert hf.distance_factor == kept.learned.distance_factor
    info = d.odometry_store.info(hf, None)
    assert (info.source, info.rotation_factor) == ("learned", kept.learned.rotation_factor)
    # ... unless the user turns it off
    off = {"robot": {"port": url}, "nav": {"learn_odometry": False}, **state}
    d = Daemon(load_config(environ={}, cli=off))
    assert d.nav_config.heading_fix.rotation_factor is None
    assert d.odometry_store.info(d.nav_config.heading_fix, None).file is None
    spun = {"robot": {"port": url}, "nav": {"rotation_factor": 1.01}, **state}
    d = Daemon(load_config(environ={}, cli=spun))  # calibrated by hand since: the config's
    info = d.odometry_store.info(d.nav_config.heading_fix, None)
    assert (info.source, info.rotation_factor) == ("config", 1.01)
