"""`pioneer-bridge calibrate` against the emulator in this process (sim://): the spin goes
through the real protocol, and what it prints is a config the daemon loads."""

from __future__ import annotations

from pathlib import Path

import pytest

from bridge.cli import main
from bridge.config import ConfigError, load_config
from bridge.tomledit import save_value, with_key
from protocol import params_for
from sim_firmware.robot import SimRobot
from sim_firmware.world import load_world

URL = "sim://office?seed={seed}&time_scale=20"


@pytest.fixture(autouse=True)
def _patient_link(monkeypatch: pytest.MonkeyPatch) -> None:
    """The firmware thread, the spin and the other test workers share this box: at 20x real
    time the default 1 s SIP timeout is 50 ms of wall time, and a stall that long under load
    would read as a lost link (tests/bridge/inproc.py does the same for its robots)."""
    monkeypatch.setenv("PIONEER_BRIDGE_LINK_SIP_TIMEOUT", "10")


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


def test_save_writes_the_factor_into_the_config_file_and_keeps_the_rest(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`--save`: the factor lands under [nav] of the --config file, which still loads; its
    other lines and comments are kept."""
    cfg = tmp_path / "robot.toml"
    head = f'# our robot\n[robot]\nport = "{URL.format(seed=3)}"  # the emulator\n\n'
    cfg.write_text(head + '[nav]\nmode = "paper"\n# rotation_factor = 1.0 (old guess)\n')
    assert main(["calibrate", "--config", str(cfg), "--time-scale", "20", "--save"]) == 0
    out, err = capsys.readouterr()
    text = cfg.read_text()
    assert text.startswith(head + "[nav]\nrotation_factor = ")
    assert text.endswith('mode = "paper"\n# rotation_factor = 1.0 (old guess)\n')
    loaded = load_config(cfg, environ={})
    assert loaded.nav.mode == "paper"
    assert f"rotation_factor = {loaded.nav.rotation_factor:.4f}" in out
    assert f"saved nav.rotation_factor = {loaded.nav.rotation_factor:.4f}" in err
    robot = SimRobot(load_world("office"), params_for("p3dx-sh"), seed=3, noise=True)
    assert loaded.nav.rotation_factor == pytest.approx(robot.odometry.rotation_factor, abs=0.004)


def test_save_needs_a_config_file(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", "--port", URL.format(seed=1), "--save"]) == 2
    assert "--save needs --config FILE" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("before", "after"),
    [
        ("", "[nav]\nrotation_factor = 1.0150\n"),
        ('[robot]\nname = "r1"', '[robot]\nname = "r1"\n\n[nav]\nrotation_factor = 1.0150\n'),
        (
            "[nav]  # navigation\nrotation_factor = 0.99  # old\n[log]\nlevel = 'info'\n",
            "[nav]  # navigation\nrotation_factor = 1.0150\n[log]\nlevel = 'info'\n",
        ),
        (
            "[loop]\nrate = 10\n[nav]\nmode = 'planned'\n",
            "[loop]\nrate = 10\n[nav]\nrotation_factor = 1.0150\nmode = 'planned'\n",
        ),
    ],
)
def test_with_key_edits_only_the_key_line(before: str, after: str) -> None:
    assert with_key(before, "nav", "rotation_factor", "1.0150") == after


def test_an_edit_that_would_not_load_is_refused_and_the_file_kept(tmp_path: Path) -> None:
    """A file that sets the key where the line editor does not look (an inline table), or a
    value out of range: ConfigError, the file unchanged, no temporary file left."""
    inline = tmp_path / "inline.toml"
    inline.write_text("nav = { mode = 'paper' }\n")
    with pytest.raises(ConfigError, match="would not load"):
        save_value(inline, "nav", "rotation_factor", "1.0150")
    assert inline.read_text() == "nav = { mode = 'paper' }\n"
    bad = tmp_path / "bad.toml"
    bad.write_text("[nav]\n")
    with pytest.raises(ConfigError, match="rotation_factor"):
        save_value(bad, "nav", "rotation_factor", "1.5")
    assert bad.read_text() == "[nav]\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "inline.toml"]
    with pytest.raises(ConfigError, match="cannot read"):
        save_value(tmp_path / "missing.toml", "nav", "rotation_factor", "1.0150")
