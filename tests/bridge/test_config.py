"""Config: TOML file, env overrides, CLI precedence, errors naming field and range."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from bridge.config import ConfigError, example_toml, load_config


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "bridge.toml"
    p.write_text(text)
    return p


def test_defaults_listen_loopback_only_and_scouting_off() -> None:
    cfg = load_config(environ={})
    assert cfg.zenoh.listen == ["tcp/127.0.0.1:7447"]
    assert cfg.zenoh.multicast_scouting is False
    assert cfg.robot.baud == 9600
    assert cfg.loop.rate == 10.0
    assert cfg.key_prefix == "pioneer/pioneer1"


def test_precedence_file_env_cli(tmp_path: Path) -> None:
    p = write(tmp_path, '[robot]\nname = "r2"\nport = "/dev/ttyUSB3"\n[loop]\nrate = 20\n')
    cfg = load_config(p, environ={})
    assert (cfg.robot.name, cfg.robot.port, cfg.loop.rate) == ("r2", "/dev/ttyUSB3", 20.0)
    env = {"PIONEER_BRIDGE_LOOP_RATE": "25", "PIONEER_BRIDGE_PORT": "socket://127.0.0.1:8101"}
    cfg = load_config(p, environ=env)
    assert cfg.loop.rate == 25.0 and cfg.robot.port == "socket://127.0.0.1:8101"
    cfg = load_config(p, environ=env, cli={"loop": {"rate": 50}, "robot": {"name": "r3"}})
    assert cfg.loop.rate == 50.0 and cfg.key_prefix == "pioneer/r3"


def test_env_lists() -> None:
    env = {"PIONEER_BRIDGE_ZENOH_CONNECT": "tcp/10.0.0.1:7447, tcp/10.0.0.2:7447"}
    assert load_config(environ=env).zenoh.connect == ["tcp/10.0.0.1:7447", "tcp/10.0.0.2:7447"]
    env = {"PIONEER_BRIDGE_LISTEN": '["tcp/0.0.0.0:7447"]'}
    assert load_config(environ=env).zenoh.listen == ["tcp/0.0.0.0:7447"]


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[loop]\nrate = 80\n", "loop.rate"),
        ("[loop]\nrate = 80\n", "<= 50.0"),
        ("[robot]\nbaud = 1234\n", "robot.baud"),
        ("[robot]\nbaud = 1234\n", "9600"),
        ("[limits]\nmax_v = -1\n", ">= 0.0"),
        ("[robot]\nspeed = 3\n", "robot.speed: unknown field"),
        ("[zenoh]\nlisten = ['nonsense']\n", "zenoh.listen"),
        ("[robot]\nname = 'a/b'\n", "robot.name"),
        ("[loop\n", "invalid TOML"),
    ],
)
def test_errors_name_field_and_range(tmp_path: Path, text: str, needle: str) -> None:
    with pytest.raises(ConfigError) as ei:
        load_config(write(tmp_path, text), environ={})
    assert needle in str(ei.value)


def test_env_error_named() -> None:
    with pytest.raises(ConfigError, match="PIONEER_BRIDGE_NOPE"):
        load_config(environ={"PIONEER_BRIDGE_NOPE": "1"})
    with pytest.raises(ConfigError, match=r"environment.*\n.*loop.rate"):
        load_config(environ={"PIONEER_BRIDGE_RATE": "0"})


def test_example_toml_is_valid_and_complete(tmp_path: Path) -> None:
    text = example_toml()
    tomllib.loads(text)
    assert load_config(write(tmp_path, text), environ={}) == load_config(environ={})


def test_check_config_cli(tmp_path: Path) -> None:
    good = write(tmp_path, "[loop]\nrate = 20\n")
    r = subprocess.run(
        [sys.executable, "-m", "bridge", "check-config", str(good)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 0, r.stderr
    assert "OK" in r.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text("[loop]\nrate = 500\n[link]\nsip_timeout = 0\n")
    r = subprocess.run(
        [sys.executable, "-m", "bridge", "check-config", str(bad)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2
    assert "loop.rate" in r.stderr and "link.sip_timeout" in r.stderr
    assert "allowed range" in r.stderr


def test_schema_command_lists_every_message() -> None:
    import json

    r = subprocess.run(
        [sys.executable, "-m", "bridge", "schema"], capture_output=True, text=True, timeout=30
    )
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["schema_version"] == "1.4"
    models = set(doc["models"])
    assert {
        "Odom",
        "Sonar",
        "Status",
        "Nav",
        "GoalCmd",
        "GoalReply",
        "VelCmd",
        "EstopCmd",
        "Info",
    } <= models
    assert doc["keys"]["goal"]["role"].startswith("query")
    assert doc["models"]["Odom"]["required"] == ["t", "x", "y", "theta", "v", "w"]
    # 1.2: honest goal outcomes and the pose estimate with its covariance
    nav = doc["models"]["Nav"]
    assert {"pose", "pose_cov", "pose_sigma", "localization"} <= set(nav["properties"])
    defs = nav["$defs"]
    assert "reached_uncertain" in defs["GoalResult"]["properties"]["outcome"]["enum"]
    assert {"sigma", "error_bound", "radius"} <= set(defs["GoalResult"]["properties"])
    assert {"radius_growth", "k_sigma"} <= set(defs["GoalMsg"]["properties"])
    reply = doc["models"]["GoalReply"]["properties"]
    assert {"tolerance", "radius", "radius_growth", "k_sigma"} <= set(reply)
    # 1.4: the odometry calibration in force and learned
    info = doc["models"]["Info"]
    assert "odometry" in info["properties"]
    assert {"source", "file", "learned"} <= set(info["$defs"]["OdometryInfo"]["properties"])


def test_journald_logging_has_no_timestamps(monkeypatch: pytest.MonkeyPatch) -> None:
    import logging

    from bridge.logsetup import setup_logging

    rec = logging.LogRecord("bridge.x", logging.WARNING, __file__, 1, "hello", None, None)
    monkeypatch.setenv("JOURNAL_STREAM", "8:1234")
    setup_logging("INFO")
    text = logging.getLogger().handlers[0].format(rec)
    assert text == "<4>bridge.x: hello"
    monkeypatch.delenv("JOURNAL_STREAM")
    setup_logging("INFO")
    text = logging.getLogger().handlers[0].format(rec)
    assert text.endswith("WARNING bridge.x: hello") and text[:4].isdigit()


def test_robot_model_auto_or_known() -> None:
    assert load_config(environ={}).robot.model == "auto"
    cfg = load_config(environ={"PIONEER_BRIDGE_ROBOT_MODEL": "P3DX-SH"})
    assert cfg.robot.model == "p3dx-sh"
    with pytest.raises(ConfigError, match=r"robot.model: .*'auto' or one of p2dx"):
        load_config(environ={"PIONEER_BRIDGE_ROBOT_MODEL": "zx-81"})


def test_env_baud_literals_coerced() -> None:
    # "9600" from the environment is a str; the Literal[int] baud fields need an int
    c = load_config(
        None, environ={"PIONEER_BRIDGE_ROBOT_BAUD": "38400", "PIONEER_BRIDGE_SWITCH_BAUD": "0"}
    )
    assert (c.robot.baud, c.robot.switch_baud) == (38400, 0)
    with pytest.raises(ConfigError, match=r"robot\.baud"):
        load_config(None, environ={"PIONEER_BRIDGE_ROBOT_BAUD": "1234"})


def test_nav_keys_reach_the_navigator_and_the_arrival_rule(tmp_path: Path) -> None:
    """Each localisation switch turns its correction off in the navigator the daemon builds;
    odometry_error (opt-in growing radius), k_sigma and approach set the arrival rule, and an
    accepted goal's reply states the tolerance and radius in force."""
    from bridge.loop import Daemon
    from control.navigator import NavigatorConfig

    default = Daemon(load_config(environ={}))
    assert default.nav_config == NavigatorConfig()  # all corrections on, the navigator's defaults
    assert default.machine.arrival.grow_with_path == 0.0
    p = write(
        tmp_path,
        "[nav]\nheading_fix = false\ndrift_cal = false\nscale_fix = false\nside_fit = false\n"
        "building_evidence = false\n"
        "odometry_error = 0.02\nk_sigma = 3\napproach = 0.8\nrotation_factor = 1.021\n",
    )
    cfg = load_config(p, environ={"PIONEER_BRIDGE_NAV_WALL_FIT": "false"})
    d = Daemon(cfg)
    hf = d.nav_config.heading_fix
    switches = (hf.enabled, hf.wall_fit, hf.drift_cal, hf.scale_fix, hf.side_fit)
    assert (*switches, hf.building_evidence) == (False,) * 6
    assert hf.rotation_factor == 1.021  # pioneer-bridge calibrate's result
    assert hf.gain == NavigatorConfig().heading_fix.gain  # the rest stays at its default
    a = d.machine.arrival
    assert (a.grow_with_path, a.k_sigma, a.approach) == (0.02, 3.0, 0.8)
    dec = d.machine.request_goal(2.0, 1.0, 0.3, 0.0, link_ok=True)
    reply = d.goal_reply(dec)
    assert reply.accepted and reply.id == "g1"
    assert (reply.tolerance, reply.radius, reply.radius_growth, reply.k_sigma) == (
        0.3,
        0.3,
        0.02,
        3.0,
    )
    g = d.machine.goal
    assert g is not None
    g.travelled = 20.0  # the radius in force grows with the path (paper Sec. V)
    nav = d.nav(1.0)
    assert nav.goal is not None and nav.goal.radius == pytest.approx(0.4)
    assert nav.goal.radius_growth == 0.02 and nav.goal.k_sigma == 3.0
    assert d.goal_reply(d.machine.request_goal(1e9, 0, None, 1.0, True)).reason


def test_relative_paths_in_a_file_are_relative_to_the_file(tmp_path: Path) -> None:
    """The unit runs the daemon from /: a config's map, state directory and certificates
    are found beside the config file, whatever the working directory; absolute paths and
    paths from the environment or the command line stay as given."""
    etc = tmp_path / "etc"
    etc.mkdir()
    f = etc / "bridge.toml"
    f.write_text('[nav]\nmap = "maps/office.map"\n[state]\ndir = "/var/lib/pb"\n')
    cfg = load_config(f)
    assert cfg.nav.map == etc / "maps" / "office.map" and cfg.nav.mode == "planned"
    assert cfg.state.dir == Path("/var/lib/pb")
    cfg = load_config(f, environ={"PIONEER_BRIDGE_STATE_DIR": "st"}, cli={"nav": {"map": "m.map"}})
    assert cfg.state.dir == Path("st") and cfg.nav.map == Path("m.map")
