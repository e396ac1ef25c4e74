"""The fleet router (`python -m bridge.router`) and two real daemons that connect out to it.

Mutual TLS: every node has a certificate from the test CA; the router's ACL matches common
names, each daemon's own ACL admits only the router (``access.router``). A second module rig
does the same with user/password over server-side TLS. Negative checks ("nothing delivered")
wait NEGATIVE_WAIT s only after an operator's command on the same robot has proved the path live.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import zenoh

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
    status_of,
    tls_endpoint,
    tool_config,
    wait_log,
    write_toml,
)

ROBOTS = ("r1", "r2")
NAMES = ("router", *ROBOTS, "op", "viewer")


@dataclass
class Fleet:
    endpoint: str
    pki: Pki
    router: Proc
    robots: dict[str, Proc]


def wait_telemetry(fleet: Fleet) -> None:
    """An operator sees every robot's status through the router (a wildcard subscription),
    each with its robot link up."""
    with zenoh.open(tool_config(fleet.endpoint, fleet.pki, "op")) as s:
        inbox = Inbox()
        sub = s.declare_subscriber("pioneer/*/status", inbox.add)
        want = {f"pioneer/{r}/status" for r in fleet.robots}
        ok = inbox.wait(lambda _: all(linked(inbox, f"pioneer/{r}") for r in fleet.robots), 30.0)
        sub.undeclare()
    if not ok:
        logs = "\n".join(p.text()[-1500:] for p in (fleet.router, *fleet.robots.values()))
        raise AssertionError(f"telemetry of {want - inbox.keys()} never came:\n{logs}")


@pytest.fixture(scope="module")
def mtls(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Fleet]:
    tmp = tmp_path_factory.mktemp("mtls")
    pki = make_pki(tmp / "pki", NAMES)
    ep = tls_endpoint()
    lv = pki.leaves
    router = start_router(
        tmp,
        write_toml(
            tmp / "router.toml",
            {
                "router": {"listen": [ep], "robots": list(ROBOTS)},
                "access": {
                    "enabled": True,
                    "auth": "mtls",
                    "operators": ["op"],
                    "viewers": ["viewer"],
                    "tls_root_ca": pki.ca.cert,
                    "tls_certificate": lv["router"].cert,
                    "tls_private_key": lv["router"].key,
                },
            },
        ),
    )
    robots: dict[str, Proc] = {}
    try:
        for i, name in enumerate(ROBOTS):
            access = {
                "enabled": True,
                "auth": "mtls",
                "router": "router",
                "tls_root_ca": pki.ca.cert,
                "tls_certificate": lv[name].cert,
                "tls_private_key": lv[name].key,
            }
            robots[name] = start_robot(tmp, name, robot_toml(tmp, name, ep, 1 + i, access))
        fleet = Fleet(ep, pki, router, robots)
        wait_telemetry(fleet)
        yield fleet
    finally:
        codes = [p.stop() for p in robots.values()]
        codes.append(router.stop())
    assert codes == [0] * len(codes), codes  # SIGTERM: clean exits
    for p in (router, *robots.values()):
        assert "Traceback" not in p.text(), p.text()


def _stop_arrives(fleet: Fleet, robot: str) -> None:
    """Operator control: a stop put on ``robot`` must be delivered (its log says so)."""
    before = fleet.robots[robot].text().count("stop requested")
    with zenoh.open(tool_config(fleet.endpoint, fleet.pki, "op")) as s:
        s.put(f"pioneer/{robot}/cmd/stop", json.dumps({}))
        wait_log_count(fleet.robots[robot], "stop requested", before + 1)


def wait_log_count(p: Proc, text: str, n: int, timeout: float = TIMEOUT) -> None:
    end = time.monotonic() + timeout
    while p.text().count(text) < n:
        if time.monotonic() > end:
            raise AssertionError(f"{text!r} not seen {n}x in {p.log.name}:\n{p.text()[-2000:]}")
        time.sleep(0.02)


def test_operator_goal_reaches_robot1_only(mtls: Fleet) -> None:
    with zenoh.open(tool_config(mtls.endpoint, mtls.pki, "op")) as s:
        replies = goal(s, "pioneer/r1", 0.4)
        assert len(replies) == 1 and replies[0]["accepted"], replies
        gid = replies[0]["id"]
        inbox = Inbox()
        sub = s.declare_subscriber("pioneer/r1/status", inbox.add)
        assert inbox.wait(lambda _: status_of(inbox, "pioneer/r1") is not None, TIMEOUT)
        sub.undeclare()
    wait_log(mtls.robots["r1"], f"goal {gid} accepted")
    assert "accepted" not in mtls.robots["r2"].text()


def test_viewer_reads_but_its_commands_are_refused(mtls: Fleet) -> None:
    with zenoh.open(tool_config(mtls.endpoint, mtls.pki, "viewer")) as s:
        inbox = Inbox()
        sub = s.declare_subscriber("pioneer/r1/status", inbox.add)
        assert inbox.wait(lambda _: status_of(inbox, "pioneer/r1") is not None, TIMEOUT)
        info = [r.ok.payload.to_string() for r in s.get("pioneer/r1/info", timeout=3) if r.ok]
        assert len(info) == 1 and json.loads(info[0])["key_prefix"] == "pioneer/r1"
        assert goal(s, "pioneer/r1", 0.3, timeout=NEGATIVE_WAIT) == []  # refused at the router
        s.put("pioneer/r1/cmd/estop", json.dumps({"action": "engage"}))
        _stop_arrives(mtls, "r1")  # the path is live: an operator's command got through
        assert not inbox.wait(
            lambda _: bool((status_of(inbox, "pioneer/r1") or {})["estop"]), NEGATIVE_WAIT
        )
        sub.undeclare()
    assert "e-stop engaged" not in mtls.robots["r1"].text()
    assert "goal (0.30" not in mtls.robots["r1"].text()  # neither accepted nor rejected


@pytest.mark.parametrize("who", [None, "foreign:op"])
def test_no_certificate_or_another_ca_gets_nothing(mtls: Fleet, who: str | None) -> None:
    """No client certificate, or one from another CA with an operator's CN: the TLS handshake
    fails, a client-mode open() raises (measured with 1.10.2)."""
    with pytest.raises(zenoh.ZError):
        zenoh.open(tool_config(mtls.endpoint, mtls.pki, who))
    _stop_arrives(mtls, "r1")
    assert "e-stop engaged" not in mtls.robots["r1"].text()


def test_plain_tcp_to_the_tls_router_fails_cleanly(mtls: Fleet, tmp_path: Path) -> None:
    tcp = mtls.endpoint.replace("tls/", "tcp/")
    with pytest.raises(zenoh.ZError):
        zenoh.open(tool_config(tcp, mtls.pki, "op"))
    # a router config with a plain listen endpoint is refused while require_tls (the default)
    conf = tmp_path / "plain.toml"
    conf.write_text(
        mtls.router.log.parent.joinpath("router.toml").read_text().replace("tls/", "tcp/")
    )
    r = subprocess.run(
        [sys.executable, "-m", "bridge.router", "--config", str(conf), "--check"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2 and "require_tls" in r.stderr and "is not tls/" in r.stderr


def test_robot2_cannot_publish_under_robot1(mtls: Fleet) -> None:
    with (
        zenoh.open(tool_config(mtls.endpoint, mtls.pki, "op")) as op,
        zenoh.open(tool_config(mtls.endpoint, mtls.pki, "r2")) as r2,
    ):
        inbox = Inbox()
        sub = op.declare_subscriber("pioneer/*/forged", inbox.add)
        # control: robot 2 under its own prefix reaches the operator
        assert _put_until_seen(r2, inbox, "pioneer/r2/forged", "own")
        r2.put("pioneer/r1/forged", "by-r2")
        r2.put("pioneer/r1/cmd/estop", json.dumps({"action": "engage"}))
        _stop_arrives(mtls, "r1")
        assert not inbox.wait(lambda items: ("pioneer/r1/forged", "by-r2") in items, NEGATIVE_WAIT)
        # nor may it command robot 1 or read robot 1's telemetry
        assert goal(r2, "pioneer/r1", 0.2, timeout=NEGATIVE_WAIT) == []
        sub.undeclare()
    assert "e-stop engaged" not in mtls.robots["r1"].text()


def _put_until_seen(s: zenoh.Session, inbox: Inbox, key: str, tag: str) -> bool:
    """Publish until the subscriber sees it (its declaration may still be on its way)."""
    end = time.monotonic() + TIMEOUT
    while time.monotonic() < end:
        s.put(key, tag)
        if inbox.wait(lambda items: (key, tag) in items, 0.1):
            return True
    return False
