"""The fleet router with user/password authentication over server-side TLS: the daemon behind it
keeps no ACL of its own (``access.enabled = false``) and presents ``user`` + ``password_file``;
tools verify the router with the CA. A wrong password, a viewer's command and robot 2's
publications under robot 1 get nothing; check-config warns about passwords over plain TCP."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from bridge.access import client_usrpwd_json5
from tests.bridge.procs import Proc
from tests.fleet.rig import (
    NEGATIVE_WAIT,
    TIMEOUT,
    Inbox,
    Pki,
    goal,
    linked,
    make_pki,
    robot_toml,
    start_robot,
    start_router,
    tls_endpoint,
    tool_config,
    wait_log,
    write_toml,
)

USERS = {"r1": "r1-pw", "r2": "r2-pw", "op": "op-pw:x", "viewer": "view-pw"}


def _secret(path: Path, text: str) -> Path:
    path.write_text(text)
    path.chmod(0o600)
    return path


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, Pki, dict, Proc]]:
    tmp = tmp_path_factory.mktemp("usrpwd")
    pki = make_pki(tmp / "pki", ("router",))
    users = _secret(tmp / "users", "".join(f"{u}:{p}\n" for u, p in USERS.items()))
    pw = {u: _secret(tmp / f"{u}.pw", p + "\n") for u, p in USERS.items()}
    pw["wrong"] = _secret(tmp / "wrong.pw", "nope\n")
    ep = tls_endpoint()
    router = start_router(
        tmp,
        write_toml(
            tmp / "router.toml",
            {
                "router": {"listen": [ep], "robots": ["r1", "r2"]},
                "access": {
                    "enabled": True,
                    "auth": "usrpwd",
                    "users_file": users,
                    "operators": ["op"],
                    "viewers": ["viewer"],
                    "tls_certificate": pki.leaves["router"].cert,
                    "tls_private_key": pki.leaves["router"].key,
                },
            },
        ),
    )
    access = {"user": "r1", "password_file": pw["r1"], "tls_root_ca": pki.ca.cert}
    conf = robot_toml(tmp, "r1", ep, 3, access)
    r1 = start_robot(tmp, "r1", conf)
    try:
        wait_log(r1, "link connected")
        yield ep, pki, pw, r1
    finally:
        r1.stop()
        router.stop()
    assert "Traceback" not in r1.text() + router.text()


def _as(ep: str, pki: Pki, pw: dict, user: str, pwkey: str | None = None) -> zenoh.Config:
    return tool_config(ep, pki, None, client_usrpwd_json5(user, pw[pwkey or user]))


def test_usrpwd_over_tls(rig: tuple[str, Pki, dict, Proc]) -> None:
    ep, pki, pw, r1 = rig
    with zenoh.open(_as(ep, pki, pw, "op")) as op:
        inbox = Inbox()
        sub = op.declare_subscriber("pioneer/**", inbox.add)
        assert inbox.wait(lambda _: linked(inbox, "pioneer/r1"), 20.0)
        replies = goal(op, "pioneer/r1", 0.4)
        assert len(replies) == 1 and replies[0]["accepted"], replies
        wait_log(r1, f"goal {replies[0]['id']} accepted", TIMEOUT)
        # the viewer reads, and its e-stop never reaches the robot
        with zenoh.open(_as(ep, pki, pw, "viewer")) as viewer:
            assert goal(viewer, "pioneer/r1", 0.2, timeout=NEGATIVE_WAIT) == []
            viewer.put("pioneer/r1/cmd/estop", json.dumps({"action": "engage"}))
        # robot 2 (authenticated) may not publish under robot 1's prefix
        with zenoh.open(_as(ep, pki, pw, "r2")) as r2:
            r2.put("pioneer/r1/odom", "forged")
            r2.put("pioneer/r2/odom", "own")
            assert inbox.wait(lambda items: ("pioneer/r2/odom", "own") in items, TIMEOUT)
        op.put("pioneer/r1/cmd/stop", "{}")
        wait_log(r1, "stop requested", TIMEOUT)
        assert not inbox.wait(lambda items: ("pioneer/r1/odom", "forged") in items, NEGATIVE_WAIT)
        sub.undeclare()
    assert "e-stop engaged" not in r1.text()
    # no credentials, a wrong password, or no TLS at all: no session
    with pytest.raises(zenoh.ZError):
        zenoh.open(tool_config(ep, pki, None))
    with pytest.raises(zenoh.ZError):
        zenoh.open(_as(ep, pki, pw, "op", "wrong"))
    with pytest.raises(zenoh.ZError):
        zenoh.open(_as(ep.replace("tls/", "tcp/"), pki, pw, "op"))


def test_check_config_warns_about_passwords_without_tls(tmp_path: Path) -> None:
    pwf = _secret(tmp_path / "r1.pw", "pw\n")
    conf = write_toml(
        tmp_path / "r1.toml",
        {
            "zenoh": {"mode": "client", "listen": [], "connect": ["tcp/10.0.0.2:7447"]},
            "access": {"user": "r1", "password_file": pwf},
        },
    )
    r = subprocess.run(
        [sys.executable, "-m", "bridge", "check-config", str(conf)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 0 and "credentials would travel without TLS" in r.stdout, r.stdout
    conf.write_text(conf.read_text().replace('"tcp/', '"tls/'))
    r = subprocess.run(
        [sys.executable, "-m", "bridge", "check-config", str(conf)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 0 and "warning" not in r.stdout, r.stdout


def test_cli_tools_through_the_router(rig: tuple[str, Pki, dict, Proc]) -> None:
    """pioneer-goal with user/password and --tls-ca alone (server-side TLS) via the router."""
    ep, pki, pw, r1 = rig
    base = [sys.executable, "-m", "bridge.goal_cli", "0.3", "0", "--name", "r1"]
    base += ["--connect", ep, "--tls-ca", str(pki.ca.cert), "--wait", "2"]

    def goal_as(user: str) -> subprocess.CompletedProcess[str]:
        cmd = [*base, "--user", user, "--password-file", str(pw[user])]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=30)

    r = goal_as("viewer")
    assert r.returncode == 3, (r.returncode, r.stdout, r.stderr)  # no answer: refused
    r = goal_as("op")
    assert r.returncode in (0, 5) and "accepted" in r.stdout, (r.returncode, r.stdout, r.stderr)
    gid = r.stdout.split("goal ", 1)[1].split()[0]
    wait_log(r1, f"goal {gid} accepted", TIMEOUT)
