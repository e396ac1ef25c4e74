"""systemd units: `systemd-analyze verify` must print nothing (it exits 0 even on bad keys)."""

from __future__ import annotations

import configparser
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
UNITS = ("pioneer-bridge.service", "pioneer-sim.service", "pioneer-router.service")
INSTALL_VENV = "/opt/pioneer-bridge/venv"


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze absent")
@pytest.mark.parametrize("unit", UNITS)
def test_unit_verifies_clean(tmp_path: Path, unit: str) -> None:
    venv = Path(sys.executable).parent.parent  # ExecStart must exist for verify
    text = (ROOT / "systemd" / unit).read_text().replace(INSTALL_VENV, str(venv))
    (tmp_path / unit).write_text(text)
    r = subprocess.run(
        ["systemd-analyze", "verify", str(tmp_path / unit)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0
    assert r.stdout + r.stderr == ""


def _service(unit: str) -> configparser.SectionProxy:
    cp = configparser.ConfigParser(strict=False, interpolation=None)
    cp.optionxform = str  # type: ignore[assignment,method-assign]
    cp.read(ROOT / "systemd" / unit)
    return cp["Service"]


def test_bridge_unit_contract() -> None:
    s = _service("pioneer-bridge.service")
    assert s["Type"] == "notify" and s["Restart"] == "on-failure"
    assert "WatchdogSec" in s and s["SupplementaryGroups"] == "dialout"
    assert s["ProtectSystem"] == "strict" and "PrivateDevices" not in s
    assert s["ExecStart"].startswith(INSTALL_VENV + "/bin/pioneer-bridge run")


def test_router_unit_contract() -> None:
    s = _service("pioneer-router.service")
    assert s["Type"] == "notify" and s["Restart"] == "on-failure" and "WatchdogSec" in s
    assert (
        s["ExecStart"]
        == INSTALL_VENV + "/bin/pioneer-router --config /etc/pioneer-router/router.toml"
    )
    assert s["ExecStartPre"] == s["ExecStart"] + " --check"
    assert s["PrivateDevices"] == "yes" and s["ProtectSystem"] == "strict"


def test_udev_rule_makes_dev_pioneer() -> None:
    text = (ROOT / "systemd" / "70-pioneer.rules").read_text()
    active = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    assert any('SYMLINK+="pioneer"' in ln for ln in active)
    assert any('GROUP="dialout"' in ln for ln in active)


def test_shipped_config_is_valid_and_complete() -> None:
    from bridge.config import BridgeConfig, example_toml, load_config

    path = ROOT / "systemd" / "bridge.toml"
    assert load_config(path, environ={}) == BridgeConfig()
    body = example_toml().split("\n", 1)[1]  # same keys and comments as the generator
    assert path.read_text().endswith(body)


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze absent")
@pytest.mark.parametrize("unit", UNITS)
def test_unit_hardening_exposure(tmp_path: Path, unit: str) -> None:
    import re

    venv = Path(sys.executable).parent.parent
    text = (ROOT / "systemd" / unit).read_text().replace(INSTALL_VENV, str(venv))
    (tmp_path / unit).write_text(text)
    r = subprocess.run(
        ["systemd-analyze", "security", "--offline=true", str(tmp_path / unit)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    m = re.search(r"Overall exposure level for \S+: ([0-9.]+)", r.stdout + r.stderr)
    assert m is not None, r.stdout + r.stderr
    assert float(m.group(1)) <= 2.5  # "OK" band; the serial device still allowed
