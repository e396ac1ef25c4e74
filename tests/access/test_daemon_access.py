"""End to end: the real daemon (`python -m bridge run`) with `[access]` enabled, the real emulator,
and the real `pioneer-goal` / `pioneer-monitor` CLIs as subprocesses. Credentials are made in
tmp_path. An unauthenticated or viewer goal is never delivered; the operator's goal is accepted."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from sim_firmware.launch import free_port
from tests.bridge.procs import Proc, start_daemon, start_sim

USERS = {"operator": "op-Secret:1", "viewer": "view-secret"}


def _secret(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    path.chmod(0o600)
    return path


def _wait_log(p: Proc, text: str, timeout: float = 20.0) -> None:
    end = time.monotonic() + timeout
    while text not in p.text():
        if p.popen.poll() is not None or time.monotonic() > end:
            raise AssertionError(f"no {text!r} in the daemon log:\n{p.text()[-3000:]}")
        time.sleep(0.02)


def _cli(module: str, *args: str, timeout: float = 30.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=timeout
    )


@pytest.fixture
def access_rig(tmp_path: Path):  # type: ignore[no-untyped-def]
    users = _secret(tmp_path / "users", "".join(f"{u}:{p}\n" for u, p in USERS.items()))
    pw = {u: _secret(tmp_path / f"{u}.pw", p + "\n") for u, p in USERS.items()}
    pw["wrong"] = _secret(tmp_path / "wrong.pw", "not-the-password\n")
    ep = f"tcp/127.0.0.1:{free_port()}"
    conf = tmp_path / "bridge.toml"
    conf.write_text(
        f'[access]\nenabled = true\nusers_file = "{users}"\n'
        'operators = ["operator"]\nviewers = ["viewer"]\n'
    )
    sim, url = start_sim(tmp_path, mode="pty", scale=5.0)
    d = start_daemon(tmp_path, port=url, endpoint=ep, scale=5.0, extra=("--config", str(conf)))
    try:
        _wait_log(d, "access control on (usrpwd)")
        _wait_log(d, "link connected")
        yield ep, pw, d
    finally:
        d.stop()
        sim.stop()


def test_cli_goal_needs_operator_credentials(access_rig) -> None:  # type: ignore[no-untyped-def]
    ep, pw, d = access_rig
    base = ("bridge.goal_cli", "0.5", "0", "--name", "t1", "--connect", ep, "--wait", "3")
    # no credentials: the link is refused, the query never reaches the daemon
    r = _cli(*base)
    assert r.returncode == 3 and "no daemon answered" in r.stderr, (r.returncode, r.stderr)
    r = _cli(*base, "--user", "operator", "--password-file", str(pw["wrong"]))
    assert r.returncode == 3, (r.returncode, r.stderr)
    r = _cli(*base, "--user", "viewer", "--password-file", str(pw["viewer"]))
    assert r.returncode == 3, (r.returncode, r.stderr)  # authenticated, not an operator
    assert "accepted" not in d.text() and "rejected" not in d.text()  # nothing delivered
    # the operator's goal is accepted (then reached or still driving when --wait expires)
    r = _cli(*base, "--user", "operator", "--password-file", str(pw["operator"]))
    assert r.returncode in (0, 5) and "goal g1 accepted" in r.stdout, (r.returncode, r.stderr)
    _wait_log(d, "goal g1 accepted", 5)
    # a viewer reads telemetry with pioneer-monitor; without credentials it gets nothing
    mon = ("bridge.monitor", "--name", "t1", "--connect", ep, "--once", "--wait", "3")
    r = _cli(*mon, "--user", "viewer", "--password-file", str(pw["viewer"]))
    assert r.returncode == 0 and "link     connected" in r.stdout, (r.returncode, r.stderr)
    r = _cli(*mon)
    assert r.returncode == 1 and "no telemetry" in r.stderr
    r = _cli(*mon, "--user", "viewer")  # both or neither
    assert r.returncode == 2 and "go together" in r.stderr
    assert "Traceback" not in d.text()


def test_bad_access_files_are_a_config_error(tmp_path: Path) -> None:
    loose = tmp_path / "users"
    loose.write_text("operator:pw\n")
    loose.chmod(0o644)
    conf = tmp_path / "bridge.toml"
    conf.write_text(f'[access]\nenabled = true\nusers_file = "{loose}"\noperators = ["operator"]\n')
    for cmd in (["check-config", str(conf)], ["run", "--config", str(conf), "--port", "x"]):
        r = _cli("bridge", *cmd)
        assert r.returncode == 2 and "chmod 600" in r.stderr, (cmd, r.returncode, r.stderr)
    open_conf = tmp_path / "open.toml"
    open_conf.write_text('[zenoh]\nlisten = ["tcp/0.0.0.0:7447"]\n')
    r = _cli("bridge", "check-config", str(open_conf))
    assert r.returncode == 0 and "warning: listening on tcp/0.0.0.0:7447 without [access]" in (
        r.stdout
    )
