"""The frictions of issue 12 that have no better home: the documented install matches the unit,
configuration errors at start, a second daemon on a Zenoh endpoint, --version, the README's
figures table, the emulator's robot list, nothing cited outside the repository."""

from __future__ import annotations

import configparser
import importlib
import importlib.machinery
import re
import shlex
import socket
import subprocess
from pathlib import Path

import pytest

from bridge.cli import main as bridge_main
from bridge.version import control_build
from sim_firmware.launch import PY
from tests.bridge.conftest import free_port
from tests.bridge.procs import start_daemon, watcher

ROOT = Path(__file__).resolve().parents[2]


def _install_block() -> list[list[str]]:
    """The shell commands of the README's one install (section "Running on a robot")."""
    text = (ROOT / "README.md").read_text()
    sec = text[text.index("## Running on a robot") :]
    block = sec[sec.index("```sh") + 5 : sec.index("```", sec.index("```sh") + 5)]
    cmds = []
    for line in block.splitlines():
        line = line.split("#", 1)[0].strip()
        for part in line.split("&&"):
            words = shlex.split(part)
            if words and words[0] == "sudo":
                words = words[1:]
            if words:
                cmds.append(words)
    return cmds


def _unit() -> configparser.ConfigParser:
    cp = configparser.ConfigParser(strict=False, interpolation=None)
    cp.optionxform = str  # type: ignore[assignment,method-assign]
    cp.read(ROOT / "systemd" / "pioneer-bridge.service")
    return cp


def test_readme_install_and_unit_agree() -> None:
    cmds = _install_block()
    unit = _unit()
    exec_start = shlex.split(unit["Service"]["ExecStart"])
    venvs = [c[3] for c in cmds if c[:3] == ["python3", "-m", "venv"]]
    assert len(venvs) == 1
    venv = venvs[0]
    assert exec_start[0] == f"{venv}/bin/pioneer-bridge"
    assert any(c[0] == f"{venv}/bin/pip" and c[1] == "install" for c in cmds)
    installed = {c[-1]: c[-2] for c in cmds if c[0] == "install" and "-d" not in c}
    config = exec_start[exec_start.index("--config") + 1]
    assert installed[config] == "systemd/bridge.toml"  # a step puts bridge.toml there
    assert any(c[0] == "install" and "-d" in c and c[-1] == str(Path(config).parent) for c in cmds)
    doc = unit["Unit"]["Documentation"]
    assert doc.startswith("file://") and doc[len("file://") :] in installed  # installed by a step
    assert (ROOT / installed[doc[len("file://") :]]).is_file()
    unit_dest = "/etc/systemd/system/pioneer-bridge.service"
    assert installed[unit_dest] == "systemd/pioneer-bridge.service"
    assert ["useradd", "--system", "--no-create-home", "--groups", "dialout", "pioneer"] in cmds
    assert unit["Service"]["User"] == "pioneer"
    header = (ROOT / "systemd" / "pioneer-bridge.service").read_text().split("[Unit]")[0]
    assert venv in header and config in header and "README.md" in header


def test_check_config_without_file_applies_env(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("PIONEER_BRIDGE_LOOP_RATE", "20")
    monkeypatch.setenv("PIONEER_BRIDGE_ROBOT_NAME", "r9")
    assert bridge_main(["check-config"]) == 0
    out = capsys.readouterr().out
    assert (
        "environment overrides applied: PIONEER_BRIDGE_LOOP_RATE, PIONEER_BRIDGE_ROBOT_NAME" in out
    )
    assert 'name = "r9"' in out and re.search(r"^rate = 20(\.0)?\b", out, re.M)


def test_misspelt_env_name_is_reported_with_the_closest(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("PIONEER_BRIDGE_LOOP_RAET", "20")
    assert bridge_main(["check-config"]) == 2
    err = capsys.readouterr().err
    assert "PIONEER_BRIDGE_LOOP_RAET: unknown field; did you mean PIONEER_BRIDGE_LOOP_RATE?" in err


def test_url_that_can_never_open_exits_2_at_start(tmp_path: Path) -> None:
    r = subprocess.run(
        [
            PY,
            "-m",
            "bridge",
            "run",
            "--port",
            "bogus://x",
            "--listen",
            f"tcp/127.0.0.1:{free_port()}",
        ],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2
    assert "robot.port" in r.stderr and "bogus://" in r.stderr and "socket://" in r.stderr


def test_missing_device_is_still_waited_for(tmp_path: Path) -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    d = start_daemon(tmp_path, port=str(tmp_path / "not-yet"), endpoint=ep, scale=1.0)
    try:
        with watcher(ep, "pioneer/t1") as w:
            w.wait_for(lambda w: w.status.link == "disconnected", 20, "daemon up, waiting")
        assert d.popen.poll() is None
    finally:
        assert d.stop() == 0


def test_second_daemon_on_the_same_endpoint_says_what_to_do(tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        ep = f"tcp/127.0.0.1:{s.getsockname()[1]}"
        r = subprocess.run(
            [PY, "-m", "bridge", "run", "--port", str(tmp_path / "none"), "--listen", ep],
            capture_output=True,
            text=True,
            timeout=30,
        )
    assert r.returncode == 1
    assert f"zenoh endpoint {ep} is already in use" in r.stderr
    assert "--listen" in r.stderr and ".rs" not in r.stderr and "/root/" not in r.stderr


VERSION = r"pioneer-bridge \d+\.\d+\.\d+ \(Zenoh API schema \d+\.\d+, control: pure\)"


def test_version() -> None:
    """`python -m bridge --version`: the process path once (the other tools are run as processes
    by their own tests; their --version is in-process below)."""
    argv = [PY, "-m", "bridge", "--version"]
    r = subprocess.run(argv, capture_output=True, text=True, timeout=30)
    assert r.returncode == 0 and re.search(VERSION, r.stdout)


def test_version_says_which_build_of_control_runs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`--version` names the control build: the source tree is pure; a package whose module is
    an extension (as the compiled install lays it out, docs/compiled.md) reads as mypyc."""
    assert control_build() == "pure"
    pkg = tmp_path / "built_ctl"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    (pkg / f"navigator{suffix}").write_bytes(b"")  # found, never loaded
    (pkg / "plain.py").write_text("")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert control_build("built_ctl.navigator") == "mypyc"
    assert control_build("built_ctl.plain") == "pure"


@pytest.mark.parametrize(
    "module",
    [
        "bridge.cli",
        "bridge.goal_cli",
        "bridge.monitor",
        "bridge.teleop",
        "bridge.estop_cli",
        "bridge.viz",
        "bridge.record",
    ],
)
def test_version_of_every_tool(module: str, capsys: pytest.CaptureFixture[str]) -> None:
    """Each console script's main (pyproject [project.scripts]) answers --version, exit 0."""
    main = importlib.import_module(module).main
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code in (0, None)
    assert re.search(VERSION, capsys.readouterr().out)


def test_sim_version() -> None:
    r = subprocess.run(
        [PY, "-m", "sim_firmware", "--version"], capture_output=True, text=True, timeout=30
    )
    assert r.returncode == 0 and re.search(r"pioneer-bridge \d+\.\d+\.\d+", r.stdout)


def test_sim_offers_every_robot_the_daemon_knows() -> None:
    from protocol.geometry import ROBOT_PARAMS

    r = subprocess.run(
        [PY, "-m", "sim_firmware", "--help"], capture_output=True, text=True, timeout=30
    )
    for name in ROBOT_PARAMS:
        assert name in r.stdout
    assert "peoplebot-sh" in ROBOT_PARAMS


def test_readme_figures_are_quoted_with_date_and_command() -> None:
    text = (ROOT / "README.md").read_text()
    sec = text[text.index("## Figures") : text.index("## Remote access")]
    assert "python -m bench.run_all" in sec and "python -m bench.table1" in sec
    assert re.search(r"20\d\d-\d\d-\d\d", sec)
    control = (ROOT / "control" / "README.md").read_text()
    nav_rows = [ln for ln in sec.splitlines() if "bench.table1" in ln and ln.startswith("|")]
    assert len(nav_rows) == 2
    date = re.search(r"20\d\d-\d\d-\d\d", nav_rows[1])
    assert date and re.search(rf"^## \w+ round \(lead, {date.group(0)}", control, re.M)
    for row in nav_rows:
        measured = row.split("|")[2]
        for num in re.findall(r"\d+\.\d+", measured):
            assert num in control, num  # quoted from the control README's results


def test_readme_says_binary_wheels_not_pure_python() -> None:
    text = (ROOT / "README.md").read_text()
    assert "pure Python + numpy" not in text and "binary wheels" in text


def test_nothing_cites_a_file_outside_the_repository() -> None:
    r = subprocess.run(
        ["git", "grep", "-nE", r"fact sheet|control-notes §|ecosystem(\.md)? §|shared/|/work/"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    hits = [ln for ln in r.stdout.splitlines() if not ln.startswith("tests/viz/test_frictions.py")]
    assert hits == []


def test_progress_bar_says_it_is_the_straight_line_distance() -> None:
    """The paper's navigator plans no path, so the bar cannot use the remaining path; it says
    what it shows instead (and may go back on a detour)."""
    import io

    from bridge.goal_cli import Follower
    from bridge.messages import GoalMsg, Nav

    out = io.StringIO()
    f = Follower("g1", out)
    for d in (5.0, 4.0, 4.5):
        goal = GoalMsg(id="g1", x=5, y=5.5, tolerance=0.25, radius=0.25, travelled=0.0)
        f.feed(Nav(t=0.0, state="navigating", goal=goal, distance=d, elapsed=1.0))
    assert "straight-line  5.00 m" in out.getvalue()
    assert "straight-line  4.00 m" not in out.getvalue()  # one line per second when not a tty


def test_progress_bar_follows_the_planned_path_when_there_is_one() -> None:
    """Planned mode: the bar is the length left along the path (``Nav.path_remaining``) against
    its length when the path came, not the straight line, which a detour makes meaningless."""
    import io

    from bridge.goal_cli import Follower, bar
    from bridge.messages import GoalMsg, Nav

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    out = Tty()
    f = Follower("g1", out)
    goal = GoalMsg(id="g1", x=5, y=5.5, tolerance=0.25, radius=0.25, travelled=0.0)
    f.feed(Nav(t=0.0, state="navigating", goal=goal, distance=3.0, elapsed=0.1))  # no path yet
    f.feed(Nav(t=0.1, state="navigating", goal=goal, distance=3.0, path_remaining=12.0))
    f.feed(Nav(t=5.0, state="navigating", goal=goal, distance=3.5, path_remaining=9.0))
    lines = out.getvalue().split("\r")[1:]
    assert "straight-line  3.00 m" in lines[0]
    assert lines[1].startswith(bar(0.0)) and "path 12.00 m" in lines[1]
    assert lines[2].startswith(bar(0.25)) and " 25%  path  9.00 m" in lines[2]


def test_figures_have_titles_axis_names_and_legends(tmp_path: Path) -> None:
    """Figs. 8-10 drawn in process; the figures' own text is read back from matplotlib."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from bridge.runreport import CtrlState, DiagView
    from sim_firmware.lab.harness import Episode, Trace
    from sim_firmware.lab.metrics import compute_metrics
    from sim_firmware.lab.plots import plot_energy, plot_path, plot_states
    from sim_firmware.world import load_world

    saved: list[Figure] = []
    orig = Figure.savefig

    def keep(self: Figure, *a: object, **k: object) -> None:
        saved.append(self)
        orig(self, *a, **k)  # type: ignore[arg-type]

    poses = [(0.1 * k, 0.0, 0.0) for k in range(50)]
    t = [0.1 * k for k in range(50)]
    m = compute_metrics(t, poses, [1.0] * 50)
    names = ("CN", "GS", "OA")
    diag = [
        DiagView(1.0 - 0.01 * k, k == 10, {n: CtrlState(k % 2 == 0) for n in names})
        for k in range(50)
    ]
    ep = Episode(m, Trace(t=t, true_pose=poses, odom_pose=poses, diag=diag), "office", 1)
    Figure.savefig = keep  # type: ignore[method-assign]
    try:
        plot_energy(ep, str(tmp_path / "8.png"))
        plot_states(ep, str(tmp_path / "9.png"))
        plot_path(load_world("office"), ep, str(tmp_path / "10.png"))
    finally:
        Figure.savefig = orig  # type: ignore[method-assign]
    f8, f9, f10 = saved
    a8 = f8.axes
    assert a8[0].get_title().startswith("Fig. 8") and "system energy V" in a8[0].get_ylabel()
    assert "(s)" in a8[-1].get_xlabel()
    assert f9.axes[0].get_title().startswith("Fig. 9") and "1 = active" in f9.axes[0].get_title()
    assert [a.get_ylabel() for a in f9.axes] == list(names) and "(s)" in f9.axes[-1].get_xlabel()
    ax = f10.axes[0]
    assert ax.get_title().startswith("Fig. 10") and ax.get_xlabel() == "x (m)"
    legend = [txt.get_text() for txt in ax.get_legend().get_texts()]
    assert any(s.startswith("start") for s in legend)
    assert any("goal" in s and "circle" in s for s in legend)
    assert any("robot every" in s and "disc" in s for s in legend)
