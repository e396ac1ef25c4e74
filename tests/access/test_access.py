"""Remote access: real Zenoh sessions on tcp/127.0.0.1, credentials made in tmp_path at test time.

A "daemon" session applies ``access_json5`` exactly as the bridge will (``zconf.session_config``
+ ``apply_json5``), subscribes ``<p>/cmd/**``, answers ``<p>/goal`` and ``<p>/info``, publishes
``<p>/odom`` and holds a liveliness token. Negative checks ("not delivered") wait NEGATIVE_WAIT s
on an event that a delivery would set, and only after a control message from an operator has
proved the path live; loopback latency measured here is < 1 ms, so the bound is > 1000x.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import zenoh
from pydantic import ValidationError

from bridge.access import (
    AccessConfig,
    access_json5,
    apply_json5,
    client_tls_json5,
    client_usrpwd_json5,
    exposure_warning,
    read_users,
)
from bridge.zconf import session_config
from sim_firmware.lab.certs import TestCA
from sim_firmware.launch import free_port

P = "pioneer/acl1"
TIMEOUT = 5.0  # positive waits (returns as soon as the event fires)
NEGATIVE_WAIT = 1.0  # bounded wait for something that must NOT happen
USERS = {"operator": "op-Secret:1", "viewer": "view-secret", "stranger": "str-secret"}


def secret_file(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    path.chmod(0o600)
    return path


@dataclass
class Inbox:
    """Thread-safe record of what Zenoh callbacks saw; waits block on a Condition."""

    items: list[str] = field(default_factory=list)
    cond: threading.Condition = field(default_factory=threading.Condition)

    def add(self, item: str) -> None:
        with self.cond:
            self.items.append(item)
            self.cond.notify_all()

    def wait_for(self, item: str, timeout: float) -> bool:
        with self.cond:
            return self.cond.wait_for(lambda: item in self.items, timeout)


@dataclass
class Daemon:
    session: zenoh.Session
    endpoint: str
    cmds: Inbox
    queries: Inbox
    odom: zenoh.Publisher
    keep: list[object]  # declared entities: a dropped liveliness token is undeclared


@contextlib.contextmanager
def _open_daemon(frag: dict, scheme: str = "tcp") -> Iterator[Daemon]:
    ep = f"{scheme}/127.0.0.1:{free_port()}"
    conf = session_config(listen=[ep])
    apply_json5(conf, frag)
    cmds, queries = Inbox(), Inbox()

    def on_goal(q: zenoh.Query) -> None:
        queries.add(f"goal:{q.payload.to_string() if q.payload else ''}")
        q.reply(f"{P}/goal", '{"accepted": true}')
        q.drop()  # finalise the reply now (docs/platform-notes.md, Zenoh sessions)

    def on_info(q: zenoh.Query) -> None:
        q.reply(f"{P}/info", '{"name": "acl1"}')
        q.drop()

    session = zenoh.open(conf)
    try:
        keep: list[object] = [
            session.declare_subscriber(f"{P}/cmd/**", lambda s: cmds.add(s.payload.to_string())),
            session.declare_queryable(f"{P}/goal", on_goal),
            session.declare_queryable(f"{P}/info", on_info),
            session.liveliness().declare_token(f"{P}/alive"),
        ]
        odom = session.declare_publisher(f"{P}/odom")
        yield Daemon(session, ep, cmds, queries, odom, keep)
    finally:
        session.close()


def _client(daemon: Daemon, frag: dict | None, mode: str = "peer") -> zenoh.Session:
    conf = session_config(mode=mode, connect=[daemon.endpoint])
    if frag:
        apply_json5(conf, frag)
    return zenoh.open(conf)


def _matching(pub: zenoh.Publisher) -> bool:
    """The stub says ``bool``; 1.10.2 returns a MatchingStatus object (docs/platform-notes.md)."""
    return bool(pub.matching_status.matching)  # type: ignore[attr-defined]


def _wait(pred: Callable[[], bool], timeout: float = TIMEOUT) -> bool:
    """Poll a Zenoh status flag (matching status has no blocking wait) until true or timeout."""
    end = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > end:
            return False
        time.sleep(0.005)
    return True


def _wait_peers(s: zenoh.Session, n: int) -> bool:
    return _wait(lambda: len(list(s.info.peers_zid())) == n)


def _receives_telemetry(
    daemon: Daemon, s: zenoh.Session, tag: str, timeout: float = TIMEOUT
) -> bool:
    got = Inbox()
    sub = s.declare_subscriber(f"{P}/odom", lambda smp: got.add(smp.payload.to_string()))
    try:
        if not _wait(lambda: _matching(daemon.odom), NEGATIVE_WAIT):
            return False
        # matching may still reflect an earlier test's subscriber: re-publish until seen
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            daemon.odom.put(tag)
            if got.wait_for(tag, 0.05):
                return True
        return False
    finally:
        sub.undeclare()


def _goal_replies(s: zenoh.Session, key: str = f"{P}/goal") -> list[str]:
    return [r.ok.payload.to_string() for r in s.get(key, payload="{}", timeout=2.0) if r.ok]


def _control_goal(daemon: Daemon, operator_frag: dict, tag: str) -> None:
    """An operator's put must arrive: proves the daemon's path is live right now."""
    with _client(daemon, operator_frag) as op:
        pub = op.declare_publisher(f"{P}/cmd/goal")
        assert _wait(lambda: _matching(pub))
        pub.put(tag)
        assert daemon.cmds.wait_for(tag, TIMEOUT)


# --- fixtures -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def creds(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("creds")
    out = {"users": secret_file(d / "users", "".join(f"{u}:{p}\n" for u, p in USERS.items()))}
    for user, pw in USERS.items():
        out[user] = secret_file(d / f"{user}.pw", pw + "\n")
    out["wrong"] = secret_file(d / "wrong.pw", "not-the-password\n")
    out["daemon"] = secret_file(d / "daemon.pw", "daemon-secret\n")
    return out


@pytest.fixture(scope="module")
def access(creds: dict[str, Path]) -> AccessConfig:
    return AccessConfig(
        enabled=True,
        users_file=creds["users"],
        user="bridge",
        password_file=creds["daemon"],
        operators=["operator"],
        viewers=["viewer"],
    )


@pytest.fixture(scope="module")
def daemon(access: AccessConfig) -> Iterator[Daemon]:
    with _open_daemon(access_json5(P, access)) as d:
        yield d


@pytest.fixture(scope="module")
def as_user(creds: dict[str, Path]) -> Callable[[str, str | None], dict]:
    def frag(user: str, pw: str | None = None) -> dict:
        return client_usrpwd_json5(user, creds[pw or user])

    return frag


# --- the fragment ---------------------------------------------------------------------------


def test_disabled_adds_nothing() -> None:
    assert access_json5(P, AccessConfig()) == {}


def test_fragment_shape(access: AccessConfig, creds: dict[str, Path]) -> None:
    frag = access_json5(P, access)
    usrpwd = frag["transport"]["auth"]["usrpwd"]
    assert usrpwd == {
        "dictionary_file": str(creds["users"].resolve()),
        "user": "bridge",
        "password": "daemon-secret",
    }
    acl = frag["access_control"]
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    assert rules["operator-cmd"]["key_exprs"] == [f"{P}/cmd/**"]
    assert rules["operator-goal"]["key_exprs"] == [f"{P}/goal"]
    assert all(r["flows"] == ["ingress"] for i, r in rules.items() if i != "daemon-out")
    subjects = {s["id"]: s["usernames"] for s in acl["subjects"]}
    assert subjects == {"operators": ["operator"], "readers": ["operator", "viewer"]}
    conf = zenoh.Config()
    apply_json5(conf, frag)  # zenoh's own parser accepts every key and value
    assert '"default_permission":"deny"' in conf.get_json("access_control")


# --- sessions -------------------------------------------------------------------------------


def test_operator_goal_delivered_and_query_answered(daemon: Daemon, as_user: Callable) -> None:
    with _client(daemon, as_user("operator")) as op:
        pub = op.declare_publisher(f"{P}/cmd/goal")
        assert _wait(lambda: _matching(pub))
        pub.put('{"x": 1.0, "y": 2.0, "tag": "op-put"}')
        assert daemon.cmds.wait_for('{"x": 1.0, "y": 2.0, "tag": "op-put"}', TIMEOUT)
        assert _goal_replies(op) == ['{"accepted": true}']
        assert _receives_telemetry(daemon, op, "odom-op")


def test_unauthenticated_session_is_refused(daemon: Daemon, as_user: Callable) -> None:
    with pytest.raises(zenoh.ZError):  # client mode: open() itself fails
        _client(daemon, None, mode="client").close()
    with pytest.raises(zenoh.ZError):  # a wrong password is the same as none
        _client(daemon, as_user("operator", "wrong"), mode="client").close()
    with _client(daemon, None) as anon:  # peer mode opens, but no transport to the daemon
        assert str(anon.zid()) not in {str(z) for z in daemon.session.info.peers_zid()}
        n_queries = len(daemon.queries.items)
        anon.put(f"{P}/cmd/goal", "anon-goal")
        assert _goal_replies(anon) == []
        _control_goal(daemon, as_user("operator"), "control-after-anon")
        assert not daemon.cmds.wait_for("anon-goal", NEGATIVE_WAIT)
        assert len(daemon.queries.items) == n_queries


def test_viewer_reads_telemetry_but_cannot_command(daemon: Daemon, as_user: Callable) -> None:
    with _client(daemon, as_user("viewer")) as viewer:
        assert str(viewer.zid()) in {str(z) for z in daemon.session.info.peers_zid()}
        assert _receives_telemetry(daemon, viewer, "odom-viewer")
        alive = [str(r.ok.key_expr) for r in viewer.liveliness().get(f"{P}/**") if r.ok]
        assert alive == [f"{P}/alive"]
        assert [r.ok is not None for r in viewer.get(f"{P}/info", timeout=2.0)] == [True]

        pub = viewer.declare_publisher(f"{P}/cmd/goal")
        # The viewer does see the daemon's subscriber, so its put really leaves the viewer:
        # it is the daemon's ingress rule that drops it.
        assert _wait(lambda: _matching(pub))
        pub.put("viewer-goal")
        viewer.put(f"{P}/cmd/vel", "viewer-vel")
        viewer.put(f"{P}/cmd/**", "viewer-wild")
        n_queries = len(daemon.queries.items)
        for key in (f"{P}/goal", f"{P}/**", f"{P}/*", "**"):
            assert _goal_replies(viewer, key) == [], key
        _control_goal(daemon, as_user("operator"), "control-after-viewer")
        for tag in ("viewer-goal", "viewer-vel", "viewer-wild"):
            assert not daemon.cmds.wait_for(tag, NEGATIVE_WAIT if tag == "viewer-goal" else 0)
        assert len(daemon.queries.items) == n_queries  # the goal queryable never ran


def test_authenticated_but_unlisted_user_gets_nothing(daemon: Daemon, as_user: Callable) -> None:
    with _client(daemon, as_user("stranger")) as s:
        assert str(s.zid()) in {str(z) for z in daemon.session.info.peers_zid()}
        assert not _receives_telemetry(daemon, s, "odom-stranger", NEGATIVE_WAIT)
        s.put(f"{P}/cmd/goal", "stranger-goal")
        assert _goal_replies(s) == []
        _control_goal(daemon, as_user("operator"), "control-after-stranger")
        assert not daemon.cmds.wait_for("stranger-goal", NEGATIVE_WAIT)


def test_links_the_daemon_opens_carry_its_credentials_but_get_no_traffic(
    access: AccessConfig, creds: dict[str, Path], tmp_path: Path
) -> None:
    """usrpwd is one-way: the daemon proves itself to an upstream it connects to (``user`` +
    ``password_file``) but learns no user name for it, so the deny-by-default ACL blocks that link.
    Control: the same credentials without the ACL do deliver telemetry upstream."""
    up_users = secret_file(tmp_path / "up-users", "bridge:daemon-secret\n")
    up_ep = f"tcp/127.0.0.1:{free_port()}"
    up_conf = session_config(listen=[up_ep])
    apply_json5(up_conf, {"transport": {"auth": {"usrpwd": {"dictionary_file": str(up_users)}}}})
    full = access_json5(P, access)
    auth_only = {"transport": full["transport"]}
    with zenoh.open(up_conf) as up:
        got = Inbox()
        sub = up.declare_subscriber(f"{P}/odom", lambda smp: got.add(smp.payload.to_string()))
        for frag, expect in ((auth_only, True), (full, False)):
            conf = session_config(listen=[f"tcp/127.0.0.1:{free_port()}"], connect=[up_ep])
            apply_json5(conf, frag)
            with zenoh.open(conf) as d:
                assert _wait_peers(d, 1)  # the daemon's own credentials were accepted
                tag = f"upstream-{expect}"
                end = time.monotonic() + (TIMEOUT if expect else NEGATIVE_WAIT)
                while time.monotonic() < end and not got.wait_for(tag, 0.05):
                    d.put(f"{P}/odom", tag)
                assert (tag in got.items) is expect
        sub.undeclare()


# --- mutual TLS -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """ca.pem and <cn>.pem / <cn>.key (X.509 v3, SANs localhost and 127.0.0.1), made now."""
    d = tmp_path_factory.mktemp("pki")
    ca = TestCA(d, name="ca")
    for cn in ("robot", "operator", "viewer"):
        ca.issue(cn)
    return d


def test_mtls_common_names(pki: Path) -> None:
    cfg = AccessConfig(
        enabled=True,
        auth="mtls",
        operators=["operator"],
        viewers=["viewer"],
        tls_root_ca=pki / "ca.pem",
        tls_certificate=pki / "robot.pem",
        tls_private_key=pki / "robot.key",
    )

    def cert(cn: str) -> dict:
        return client_tls_json5(pki / "ca.pem", pki / f"{cn}.pem", pki / f"{cn}.key")

    with _open_daemon(access_json5(P, cfg), scheme="tls") as daemon:
        no_cert = {"transport": {"link": {"tls": {"root_ca_certificate": str(pki / "ca.pem")}}}}
        with pytest.raises(zenoh.ZError):  # TLS handshake without a client certificate fails
            _client(daemon, no_cert, mode="client").close()
        with _client(daemon, no_cert) as anon:
            assert str(anon.zid()) not in {str(z) for z in daemon.session.info.peers_zid()}
            anon.put(f"{P}/cmd/goal", "tls-anon-goal")
        with _client(daemon, cert("viewer")) as viewer:
            assert _receives_telemetry(daemon, viewer, "odom-tls-viewer")
            viewer.put(f"{P}/cmd/goal", "tls-viewer-goal")
            assert _goal_replies(viewer) == []
        with _client(daemon, cert("operator")) as op:
            pub = op.declare_publisher(f"{P}/cmd/goal")
            assert _wait(lambda: _matching(pub))
            pub.put("tls-operator-goal")
            assert daemon.cmds.wait_for("tls-operator-goal", TIMEOUT)
            assert _goal_replies(op) == ['{"accepted": true}']
        assert not daemon.cmds.wait_for("tls-viewer-goal", NEGATIVE_WAIT)
        assert not daemon.cmds.wait_for("tls-anon-goal", 0)


# --- validation and messages ----------------------------------------------------------------


def test_config_validation() -> None:
    with pytest.raises(ValidationError, match="needs users_file"):
        AccessConfig(enabled=True, operators=["a"])
    with pytest.raises(ValidationError, match="both empty"):
        AccessConfig(enabled=True, users_file=Path("/x"))
    with pytest.raises(ValidationError, match="invalid name"):
        AccessConfig(operators=["bad:name"])
    with pytest.raises(ValidationError, match="go together"):
        AccessConfig(user="bridge")
    with pytest.raises(ValidationError, match="tls_certificate, tls_private_key"):
        AccessConfig(enabled=True, auth="mtls", viewers=["v"], tls_root_ca=Path("/ca"))
    with pytest.raises(ValidationError, match="extra"):
        AccessConfig.model_validate({"password": "inline secrets are not a field"})


def test_file_errors(tmp_path: Path, creds: dict[str, Path]) -> None:
    def cfg(users: Path, **kw: object) -> AccessConfig:
        return AccessConfig.model_validate(
            {"enabled": True, "users_file": users, "operators": ["operator"], **kw}
        )

    with pytest.raises(ValueError, match="does not exist"):
        access_json5(P, cfg(tmp_path / "missing"))
    with pytest.raises(ValueError, match="not a regular file"):
        access_json5(P, cfg(tmp_path))
    loose = tmp_path / "loose"
    loose.write_text("operator:pw\n")
    loose.chmod(0o644)
    with pytest.raises(ValueError, match=r"accessible by other users .*chmod 600"):
        access_json5(P, cfg(loose))
    comment = secret_file(tmp_path / "comment", "operator:pw\n# a comment\n")
    with pytest.raises(ValueError, match="line 2: expected 'user:password'") as e:
        access_json5(P, cfg(comment))
    assert "a comment" not in str(e.value)  # content never echoed
    with pytest.raises(ValueError, match="line 1"):
        read_users(secret_file(tmp_path / "nopw", "operator:\n"))
    with pytest.raises(ValueError, match="no user:password line"):
        read_users(secret_file(tmp_path / "empty", "\n\n"))
    with pytest.raises(ValueError, match=r"not in users_file .*: ghost"):
        access_json5(P, cfg(creds["users"], viewers=["ghost"]))
    with pytest.raises(ValueError, match=r"password_file .* does not exist"):
        access_json5(P, cfg(creds["users"], user="bridge", password_file=tmp_path / "nope"))
    with pytest.raises(ValueError, match=r"password_file .* is empty"):
        client_usrpwd_json5("operator", secret_file(tmp_path / "blank.pw", "\n"))
    with pytest.raises(ValueError, match="one line"):
        client_usrpwd_json5("operator", secret_file(tmp_path / "two.pw", "a\nb\n"))
    with pytest.raises(ValueError, match=r"tls root CA .* unreadable"):
        client_tls_json5(tmp_path / "ca", tmp_path / "c", tmp_path / "k")
    key = secret_file(tmp_path / "k.pem", "-----BEGIN PRIVATE KEY-----\n")
    key.chmod(0o644)
    with pytest.raises(ValueError, match=r"tls private key .* chmod 600"):
        client_tls_json5(key, key, key)
    assert read_users(creds["users"]) == list(USERS)


def test_exposure_warning() -> None:
    off = AccessConfig()
    assert exposure_warning(["tcp/127.0.0.1:7447", "tcp/[::1]:7447"], off) is None
    assert "without [access]" in (exposure_warning(["tcp/0.0.0.0:7447"], off) or "")
    mtls = AccessConfig.model_construct(enabled=True, auth="mtls")
    assert "not tls/" in (exposure_warning(["tcp/0.0.0.0:7447"], mtls) or "")
    assert exposure_warning(["tls/0.0.0.0:7447"], mtls) is None
    assert "denies all traffic" in (exposure_warning([], mtls, ["tcp/10.0.0.1:7447"]) or "")
