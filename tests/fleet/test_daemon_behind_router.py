"""The daemon's side of a fleet, in-process: the config fragment a daemon behind the router gets
(its ACL admits the router's CN; behind a usrpwd router only outgoing credentials), and the
check-config warnings (passwords without TLS, peer mode behind a router)."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from bridge.access import AccessConfig, access_json5, exposure_warning
from sim_firmware.lab.certs import TestCA

P = "pioneer/r1"


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("pki")
    ca = TestCA(d, name="ca")
    leaf = ca.issue("r1")
    pw = d / "r1.pw"
    pw.write_text("secret-r1\n")
    pw.chmod(0o600)
    return {"ca": ca.cert, "cert": leaf.cert, "key": leaf.key, "pw": pw}


def _mtls(files: dict[str, Path]) -> AccessConfig:
    """A robot's mutual-TLS access section that admits only the router's certificate name."""
    return AccessConfig(
        enabled=True,
        auth="mtls",
        router="router",
        tls_root_ca=files["ca"],
        tls_certificate=files["cert"],
        tls_private_key=files["key"],
    )


def test_mtls_daemon_admits_only_the_router(files: dict[str, Path]) -> None:
    cfg = _mtls(files)
    frag = access_json5(P, cfg)
    tls = frag["transport"]["link"]["tls"]
    assert tls["enable_mtls"] and tls["connect_certificate"] == str(files["cert"].resolve())
    subjects = {s["id"]: s["cert_common_names"] for s in frag["access_control"]["subjects"]}
    assert subjects == {"operators": ["router"], "readers": ["router"], "router": ["router"]}
    rules = {r["id"]: r for r in frag["access_control"]["rules"]}
    assert rules["router-declarations"]["messages"] == [
        "declare_subscriber",
        "declare_liveliness_subscriber",
        "liveliness_query",
    ]
    assert rules["daemon-out"]["key_exprs"] == [f"{P}/**"]  # what it sends stays its own


def test_usrpwd_daemon_behind_a_router_sends_credentials_only(files: dict[str, Path]) -> None:
    cfg = AccessConfig(user="r1", password_file=files["pw"], tls_root_ca=files["ca"])
    frag = access_json5(P, cfg)
    assert "access_control" not in frag
    assert frag["transport"]["auth"]["usrpwd"] == {"user": "r1", "password": "secret-r1"}
    assert frag["transport"]["link"]["tls"] == {"root_ca_certificate": str(files["ca"].resolve())}
    assert access_json5(P, AccessConfig()) == {}
    with pytest.raises(ValidationError, match="router needs enabled = true and auth = 'mtls'"):
        AccessConfig(enabled=True, users_file=files["pw"], viewers=["v"], router="router")
    with pytest.raises(ValidationError, match="tls_certificate and tls_private_key go together"):
        AccessConfig(tls_certificate=files["cert"])


def test_warnings(files: dict[str, Path]) -> None:
    creds = AccessConfig(user="r1", password_file=files["pw"])
    remote = ["tcp/10.1.2.3:7447"]
    assert "without TLS" in (exposure_warning([], creds, remote, "client") or "")
    assert exposure_warning([], creds, ["tls/10.1.2.3:7447"], "client") is None
    assert "mode = 'client'" in (exposure_warning([], creds, ["tls/10.1.2.3:7447"], "peer") or "")
    assert exposure_warning([], creds, ["tcp/127.0.0.1:7447"], "client") is None  # loopback
    mtls = _mtls(files)
    assert exposure_warning([], mtls, ["tls/router.lab:7447"], "client") is None
    usrpwd = AccessConfig(enabled=True, users_file=files["pw"], viewers=["v"])
    assert "without TLS" in (exposure_warning(["tcp/0.0.0.0:7447"], usrpwd) or "")


def test_daemon_listening_with_usrpwd_over_tls(tmp_path: Path, files: dict[str, Path]) -> None:
    """TLS on the daemon's own listen link with user/password: an operator verifying the
    daemon's certificate is delivered; plain TCP to the same port gets no session."""
    import threading

    import zenoh

    from bridge.access import apply_json5, client_server_tls_json5, client_usrpwd_json5, merge_json5
    from bridge.zconf import client_config, session_config
    from sim_firmware.launch import free_port

    users = tmp_path / "users"
    users.write_text("alice:alice-pw\n")
    users.chmod(0o600)
    alice = tmp_path / "alice.pw"
    alice.write_text("alice-pw\n")
    alice.chmod(0o600)
    cfg = AccessConfig(
        enabled=True,
        users_file=users,
        operators=["alice"],
        tls_certificate=files["cert"],
        tls_private_key=files["key"],
    )
    ep = f"tls/localhost:{free_port()}"
    conf = session_config(listen=[ep])
    apply_json5(conf, access_json5(P, cfg))
    got = threading.Event()
    with zenoh.open(conf) as daemon:
        sub = daemon.declare_subscriber(f"{P}/cmd/**", lambda s: got.set())
        auth = merge_json5(
            client_usrpwd_json5("alice", alice), client_server_tls_json5(files["ca"])
        )
        with zenoh.open(client_config([ep], mode="client", auth=auth)) as op:
            for _ in range(50):  # until the daemon's subscriber is known to this client
                op.put(f"{P}/cmd/stop", "{}")
                if got.wait(0.1):
                    break
            assert got.is_set()
        with pytest.raises(zenoh.ZError):
            zenoh.open(client_config([ep.replace("tls/", "tcp/")], mode="client", auth=auth))
        sub.undeclare()
