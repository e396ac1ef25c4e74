"""`pioneer-bridge calibrate` against the emulator in this process (sim://): the spin goes
through the real protocol, and what it prints is a config the daemon loads."""

from __future__ import annotations

from pathlib import Path

import pytest

from bridge.cli import main
from bridge.config import load_config
from protocol import params_for
from sim_firmware.robot import SimRobot
from sim_firmware.world import load_world

URL = "sim://office?seed={seed}&time_scale=20"


@pytest.mark.parametrize("seed", [3, 5])
def test_calibrate_prints_the_robots_rotation_factor_as_config(
    seed: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["calibrate", "--port", URL.format(seed=seed), "--time-scale", "20"]) == 0
    out, err = capsys.readouterr()
    assert "rotation factor" in err
    cfg_file = tmp_path / "cal.toml"
    cfg_file.write_text(out)
    factor = load_config(cfg_file, environ={}).nav.rotation_factor
    robot = SimRobot(load_world("office"), params_for("p3dx-sh"), seed=seed, noise=True)
    assert factor == pytest.approx(robot.odometry.rotation_factor, abs=0.004)


def test_a_robot_that_does_not_turn_is_reported_not_calibrated(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Motors off: the spin times out with the reason, exit 1, nothing on stdout."""
    cfg = tmp_path / "off.toml"
    cfg.write_text(f'[robot]\nport = "{URL.format(seed=1)}"\nenable_motors = false\n')
    argv = ["calibrate", "--config", str(cfg), "--time-scale", "20", "--timeout", "8"]
    assert main(argv) == 1
    out, err = capsys.readouterr()
    assert out == ""
    assert "motors off, e-stop, or the robot is blocked" in err


@pytest.mark.parametrize(("flag", "value", "message"), [("--turns", "1", "use 1.5 to 10")])
def test_bad_spin_settings_are_refused_before_the_robot_moves(
    flag: str, value: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["calibrate", "--port", URL.format(seed=1), "--time-scale", "20", flag, value]
    assert main(argv) == 1
    assert message in capsys.readouterr().err
