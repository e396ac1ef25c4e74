"""`python -m sim_firmware` argument errors and the ready line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import REPO, TIMEOUT, start_sim


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "sim_firmware", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--world", "atlantis", "--pty"), "not a bundled world"),
        (("--world", "empty"), "one of the arguments --pty --tcp is required"),
        (("--world", "empty", "--tcp", "nohost"), "expected HOST:PORT"),
        (("--world", "empty", "--tcp", "--link", "/tmp/x"), "--link needs --pty"),
        (("--world", "empty", "--pty", "--time-scale", "0"), "must be > 0"),
        (("--world", "empty", "--pty", "--robot", "amigo"), "invalid choice"),
        (("--world", "empty", "--pty", "--sonar-schedule", "some"), "invalid choice"),
        (
            ("--world", "empty", "--pty", "--sonar-model", "sonic"),
            "argument --sonar-model: invalid choice: 'sonic'",
        ),
    ],
)
def test_bad_arguments_exit_2_with_message(args: tuple[str, ...], message: str) -> None:
    r = run(*args)
    assert r.returncode == 2
    assert message in r.stderr
    assert r.stdout == ""


def test_sonar_model_parses_and_defaults_to_cone() -> None:
    from sim_firmware.cli import build_parser

    base = ["--world", "empty", "--pty"]
    assert build_parser().parse_args(base).sonar_model == "cone"
    for model in ("cone", "ray", "polaroid"):
        assert build_parser().parse_args([*base, "--sonar-model", model]).sonar_model == model


def test_sonar_model_reaches_the_running_emulator(tmp_path: Path) -> None:
    sim = start_sim(tmp_path, "--world", "office", "--tcp", "127.0.0.1:0", "--sonar-model", "ray")
    try:
        assert sim.ready.startswith("TCP ")
        assert "sonar model ray" in sim.stderr()
    finally:
        assert sim.stop() == 0


def test_help_mentions_unplug() -> None:
    r = run("--help")
    assert r.returncode == 0 and "SIGUSR1" in r.stdout


def test_port_in_use_is_a_clear_error() -> None:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        r = run("--world", "empty", "--tcp", f"127.0.0.1:{port}")
    assert r.returncode == 1 and "cannot listen" in r.stderr and r.stdout == ""
