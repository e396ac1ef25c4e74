"""Remote access: Zenoh authentication (user/password or mutual TLS) plus Zenoh access control.

Default (``enabled = false``): nothing is added; the daemon listens on loopback only with scouting
off (``zconf.session_config``). Enabled, :func:`access_json5` returns the Zenoh 1.x config fragment
to merge into the daemon's session config:

* ``transport.auth.usrpwd.dictionary_file`` (``user:password`` lines): the transport refuses any
  session without valid credentials (measured with eclipse-zenoh 1.10.2: no transport is made; a
  client-mode ``open()`` raises ``ZError``). With ``auth = "mtls"`` TLS client certificates do
  this job and the ACL matches their common names instead of user names.
* ``access_control`` with ``default_permission = "deny"``, rules checked on the daemon's own
  session: *ingress* from operators ``put``/``delete`` on ``<p>/cmd/**`` and ``query`` on
  ``<p>/goal``; *ingress* from readers (operators + viewers) subscriber/liveliness declarations on
  ``<p>/**`` and ``query`` on ``<p>/info``; *egress* to readers of the daemon's own publications,
  replies and declarations on ``<p>/**``. Anything else (an authenticated name in neither list,
  wildcard queries, the admin space) is denied.

usrpwd is one-way: whoever opens a link proves itself to the side that accepts it. Links the
daemon opens (``zenoh.connect``) authenticate the daemon (``user`` + ``password_file``) but give
it no name for the other side, so this ACL denies all traffic on them (measured). Remote tools
must connect *to* the daemon's ``listen`` endpoint, or the daemon connects out to a fleet router
(``bridge/router.py``, docs/fleet.md) that enforces the ACL for it:

* ``auth = "mtls"`` + ``router = "<router certificate CN>"``: TLS is mutual on the link the daemon
  opens too, so the daemon sees the router's verified common name (measured, 1.10.2) and its own
  ACL admits that router as operator and reader; everything else stays denied.
* usrpwd behind a router: ``enabled = false`` (no ACL on the daemon; the router's applies) with
  ``user`` + ``password_file`` (and ``tls_root_ca`` for a ``tls/`` endpoint): the disabled
  fragment still carries these outgoing credentials.

The ``tls_*`` files apply to every ``tls/`` endpoint, whatever ``auth`` is: the certificate and
key serve ``listen`` (and are the client certificate under mTLS), the CA verifies the other side.

The fragment holds the daemon's own password in clear (Zenoh has no password-file key): never log
the fragment or the resulting ``zenoh.Config`` (its ``str()`` shows the password).
"""

from __future__ import annotations

import json
import stat
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import zenoh
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

_NAME_HELP = "names must be non-empty, one line, without ':' or surrounding whitespace"

# Message kinds accepted by the Zenoh 1.10 ACL (the config parser lists exactly these).
OPERATOR_IN = ("put", "delete")  # on <p>/cmd/**
OPERATOR_QUERY = ("query",)  # on <p>/goal
READER_IN = ("declare_subscriber", "declare_liveliness_subscriber", "liveliness_query")
DAEMON_OUT = (
    "put",
    "delete",
    "reply",
    "declare_subscriber",
    "declare_queryable",
    "liveliness_token",
)


class AccessConfig(BaseModel):
    """``[access]``: who may command the robot; secrets live in files outside the repo."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    enabled: bool = Field(default=False, description="require authentication + apply the ACL")
    auth: Literal["usrpwd", "mtls"] = Field(
        default="usrpwd", description="usrpwd: user/password dictionary; mtls: client certificates"
    )
    users_file: Path | None = Field(
        default=None, description="usrpwd dictionary, one user:password per line (chmod 600)"
    )
    user: str | None = Field(
        default=None, description="the daemon's own user name when it connects out (usrpwd)"
    )
    password_file: Path | None = Field(
        default=None, description="file holding the daemon's own password (usrpwd)"
    )
    operators: list[str] = Field(
        default_factory=list, description="user names (or certificate CNs) allowed to command"
    )
    viewers: list[str] = Field(
        default_factory=list, description="user names (or certificate CNs) allowed to read only"
    )
    tls_root_ca: Path | None = Field(
        default=None, description="tls/ links: CA that signs the other side's certificate"
    )
    tls_certificate: Path | None = Field(
        default=None, description="tls/ links: this node's certificate (PEM)"
    )
    tls_private_key: Path | None = Field(
        default=None, description="tls/ links: this node's private key (PEM, chmod 600)"
    )
    router: str | None = Field(
        default=None,
        description="mtls: certificate CN of the fleet router this daemon connects out to; "
        "its traffic passes this ACL (the router enforces the fleet's)",
    )

    @field_validator("operators", "viewers")
    @classmethod
    def _names(cls, v: list[str]) -> list[str]:
        for name in v:
            _check_name(name)
        return v

    @field_validator("user", "router")
    @classmethod
    def _user(cls, v: str | None) -> str | None:
        if v is not None:
            _check_name(v)
        return v

    @model_validator(mode="after")
    def _complete(self) -> AccessConfig:
        if (self.user is None) != (self.password_file is None):
            raise ValueError("user and password_file go together (set both or neither)")
        if (self.tls_certificate is None) != (self.tls_private_key is None):
            raise ValueError("tls_certificate and tls_private_key go together")
        if self.router is not None and not (self.enabled and self.auth == "mtls"):
            raise ValueError(
                "router needs enabled = true and auth = 'mtls' (only a certificate names the "
                "router on a link the daemon opens); behind a usrpwd router set enabled = false "
                "and keep user + password_file"
            )
        if not self.enabled:
            return self
        if not self.operators and not self.viewers and self.router is None:
            raise ValueError("access enabled but operators and viewers are both empty")
        if self.auth == "usrpwd" and self.users_file is None:
            raise ValueError("auth = 'usrpwd' needs users_file (a user:password dictionary)")
        if self.auth == "mtls":
            missing = [
                n
                for n in ("tls_root_ca", "tls_certificate", "tls_private_key")
                if getattr(self, n) is None
            ]
            if missing:
                raise ValueError(f"auth = 'mtls' needs {', '.join(missing)}")
        return self


def _check_name(name: str) -> None:
    if not name or ":" in name or name != name.strip() or "\n" in name or "\r" in name:
        raise ValueError(f"invalid name {name!r}: {_NAME_HELP}")


def _read_secret_file(path: Path, what: str) -> str:
    """Text of a secret file; ValueError if missing, unreadable or open to other users."""
    try:
        st = path.stat()
    except FileNotFoundError:
        raise ValueError(f"{what} {path} does not exist") from None
    except OSError as e:
        raise ValueError(f"{what} {path} is not accessible: {e.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"{what} {path} is not a regular file")
    if st.st_mode & 0o027:
        raise ValueError(
            f"{what} {path} is accessible by other users (mode {stat.filemode(st.st_mode)}); "
            f"run: chmod 600 {path}"
        )
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        reason = e.strerror if isinstance(e, OSError) else "not UTF-8 text"
        raise ValueError(f"{what} {path} is unreadable: {reason}") from None


def read_users(path: Path) -> list[str]:
    """User names of a Zenoh usrpwd dictionary, checked the way Zenoh 1.10 parses it.

    Zenoh trims each line, skips blank lines and rejects the whole file (at ``open()``) for a
    line without ``:`` (so no comments) or with an empty password; the password may contain ':'.
    Messages name the line number, never its content.
    """
    users: list[str] = []
    for n, raw in enumerate(_read_secret_file(path, "users_file").splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        user, sep, password = line.partition(":")
        if not sep or not user or not password:
            raise ValueError(
                f"users_file {path} line {n}: expected 'user:password' "
                "(no comments, non-empty user and password)"
            )
        _check_name(user)
        users.append(user)
    if not users:
        raise ValueError(f"users_file {path} holds no user:password line")
    return users


def read_password(path: Path) -> str:
    """The single-line password in ``path`` (surrounding whitespace dropped, as Zenoh trims)."""
    text = _read_secret_file(path, "password_file").strip()
    if not text:
        raise ValueError(f"password_file {path} is empty")
    if "\n" in text:
        raise ValueError(f"password_file {path} must hold one line (the password)")
    return text


def _private(path: Path, what: str) -> str:
    """Absolute path of a private key after the same checks as a password file."""
    _read_secret_file(path, what)
    return str(path.resolve())


def _readable(path: Path, what: str) -> str:
    try:
        with path.open("rb"):
            pass
    except OSError as e:
        raise ValueError(f"{what} {path} is unreadable: {e.strerror}") from None
    return str(path.resolve())


def _check_prefix(prefix: str) -> None:
    if not prefix or prefix.startswith("/") or prefix.endswith("/") or "*" in prefix:
        raise ValueError(f"key prefix {prefix!r} must be a key without wildcards or edge '/'")


def acl_section(
    rules: list[dict[str, Any]], subjects: list[dict[str, Any]], policies: list[dict[str, Any]]
) -> dict[str, Any]:
    """Zenoh's ``access_control`` section: default deny, then these rules for these subjects."""
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def role_policies(
    field: str, operators: Sequence[str], readers: Sequence[str], reader_rules: Sequence[str]
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """ACL subjects and policies of the two roles: operators get the rules
    ``operator-cmd`` and ``operator-goal``; readers (viewers and operators) ``reader_rules``.
    ``field``: how a subject is named (``usernames`` or ``cert_common_names``)."""
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    ops = sorted(set(operators))
    rds = sorted(set(readers) | set(operators))
    if ops:
        subjects.append({"id": "operators", field: ops})
        policies.append(
            {
                "id": "operators",
                "rules": ["operator-cmd", "operator-goal"],
                "subjects": ["operators"],
            }
        )
    if rds:
        subjects.append({"id": "readers", field: rds})
        policies.append({"id": "readers", "rules": list(reader_rules), "subjects": ["readers"]})
    return subjects, policies


def acl_json5(prefix: str, operators: Sequence[str], readers: Sequence[str], field: str) -> dict:
    """The ``access_control`` object (``field``: "usernames" or "cert_common_names").

    An empty subject list would be a wildcard in Zenoh, so subjects are only emitted non-empty.
    """
    _check_prefix(prefix)
    p = prefix
    rules: list[dict[str, Any]] = [
        {
            "id": "operator-cmd",
            "messages": list(OPERATOR_IN),
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": [f"{p}/cmd/**"],
        },
        {
            "id": "operator-goal",
            "messages": list(OPERATOR_QUERY),
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": [f"{p}/goal"],
        },
        {
            "id": "reader-subscribe",
            "messages": list(READER_IN),
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": [f"{p}/**"],
        },
        {
            "id": "reader-info",
            "messages": ["query"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": [f"{p}/info"],
        },
        {
            "id": "daemon-out",
            "messages": list(DAEMON_OUT),
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": [f"{p}/**"],
        },
    ]
    subjects, policies = role_policies(
        field, operators, readers, ["reader-subscribe", "reader-info", "daemon-out"]
    )
    return acl_section(rules, subjects, policies)


def tls_json5(cfg: AccessConfig, mtls: bool) -> dict:
    """``transport.link.tls`` for the files set in ``cfg`` ({} when none): the certificate and key
    serve ``tls/`` listen endpoints and are the client certificate under mTLS; the CA verifies
    the other side (server certificates, and client certificates under mTLS)."""
    tls: dict[str, Any] = {}
    if cfg.tls_root_ca is not None:
        tls["root_ca_certificate"] = _readable(cfg.tls_root_ca, "tls_root_ca")
    if cfg.tls_certificate is not None and cfg.tls_private_key is not None:
        cert = _readable(cfg.tls_certificate, "tls_certificate")
        key = _private(cfg.tls_private_key, "tls_private_key")
        tls.update(
            listen_certificate=cert,
            listen_private_key=key,
            connect_certificate=cert,
            connect_private_key=key,
        )
    if mtls:
        tls["enable_mtls"] = True
    return {"link": {"tls": tls}} if tls else {}


def outgoing_json5(cfg: AccessConfig) -> dict:
    """Credentials and TLS for links this node opens, with no ACL and no dictionary: what a
    daemon behind a router (``enabled = false``) or a tool presents ({} when nothing is set)."""
    transport: dict[str, Any] = tls_json5(cfg, mtls=cfg.auth == "mtls")
    if cfg.user is not None and cfg.password_file is not None:
        transport["auth"] = {
            "usrpwd": {"user": cfg.user, "password": read_password(cfg.password_file)}
        }
    return {"transport": transport} if transport else {}


def access_json5(prefix: str, cfg: AccessConfig) -> dict:
    """Zenoh config fragment for the daemon; files are checked here. Disabled: only the
    outgoing credentials (``outgoing_json5``, usually {}).

    Raises ValueError naming the file and the problem (missing, unreadable, mode, format, or an
    operator/viewer absent from users_file).
    """
    if not cfg.enabled:
        return outgoing_json5(cfg)
    if cfg.auth == "usrpwd":
        assert cfg.users_file is not None  # model validator
        known = set(read_users(cfg.users_file))
        unknown = sorted((set(cfg.operators) | set(cfg.viewers)) - known)
        if unknown:
            raise ValueError(f"not in users_file {cfg.users_file}: {', '.join(unknown)}")
        usrpwd: dict[str, Any] = {"dictionary_file": str(cfg.users_file.resolve())}
        if cfg.user is not None and cfg.password_file is not None:
            usrpwd.update(user=cfg.user, password=read_password(cfg.password_file))
        transport: dict[str, Any] = {"auth": {"usrpwd": usrpwd}} | tls_json5(cfg, mtls=False)
        field = "usernames"
    else:
        assert cfg.tls_root_ca and cfg.tls_certificate and cfg.tls_private_key
        transport = tls_json5(cfg, mtls=True)
        field = "cert_common_names"
    router = [cfg.router] if cfg.router else []
    acl = acl_json5(prefix, [*cfg.operators, *router], [*cfg.viewers, *router], field)
    if cfg.router:
        # the router forwards its clients' subscriptions as they are: a tool subscribing
        # pioneer/*/status declares a key outside <p>/**, which reader-subscribe would deny (and
        # the daemon would never send); only the daemon's own keys still go out (daemon-out)
        acl["rules"].append(
            {
                "id": "router-declarations",
                "messages": list(READER_IN),
                "flows": ["ingress"],
                "permission": "allow",
                "key_exprs": ["**"],
            }
        )
        acl["subjects"].append({"id": "router", field: router})
        acl["policies"].append(
            {"id": "router", "rules": ["router-declarations"], "subjects": ["router"]}
        )
    return {"transport": transport, "access_control": acl}


def client_usrpwd_json5(user: str, password_file: Path) -> dict:
    """Fragment for a tool session (``pioneer-goal --user U --password-file F``)."""
    _check_name(user)
    return {
        "transport": {"auth": {"usrpwd": {"user": user, "password": read_password(password_file)}}}
    }


def client_tls_json5(root_ca: Path, certificate: Path, private_key: Path) -> dict:
    """Fragment for a tool session authenticating with a client certificate (``tls/`` endpoint)."""
    return {
        "transport": {
            "link": {
                "tls": {
                    "root_ca_certificate": _readable(root_ca, "tls root CA"),
                    "connect_certificate": _readable(certificate, "tls certificate"),
                    "connect_private_key": _private(private_key, "tls private key"),
                    "enable_mtls": True,
                }
            }
        }
    }


def client_server_tls_json5(root_ca: Path) -> dict:
    """Fragment for a tool that only verifies the other side's certificate (no client
    certificate: user/password over TLS)."""
    return {
        "transport": {"link": {"tls": {"root_ca_certificate": _readable(root_ca, "tls root CA")}}}
    }


def merge_json5(a: Mapping[str, Any], b: Mapping[str, Any]) -> dict[str, Any]:
    """``a`` with ``b`` merged in, nested objects key by key (``b`` wins on a leaf)."""
    out = dict(a)
    for k, v in b.items():
        old = out.get(k)
        out[k] = merge_json5(old, v) if isinstance(v, Mapping) and isinstance(old, Mapping) else v
    return out


def apply_json5(conf: zenoh.Config, fragment: Mapping[str, Any], _path: str = "") -> None:
    """Merge ``fragment`` into ``conf`` leaf by leaf (``insert_json5`` on each non-dict value)."""
    for key, value in fragment.items():
        path = f"{_path}/{key}" if _path else key
        if isinstance(value, Mapping) and value:
            apply_json5(conf, value, path)
        else:
            conf.insert_json5(path, json.dumps(value))


def _remote(endpoints: Sequence[str]) -> list[str]:
    loopback = ("127.", "[::1]", "localhost")
    return [
        ep
        for ep in endpoints
        if not ep.startswith("unixsock-stream/") and not ep.split("/", 1)[-1].startswith(loopback)
    ]


def exposure_warning(
    listen: Sequence[str],
    cfg: AccessConfig,
    connect: Sequence[str] = (),
    mode: str = "peer",
) -> str | None:
    """A warning for ``check-config``: API reachable unprotected, credentials in the clear, or a
    setting the ACL defeats."""
    remote = _remote(listen)
    if remote and not cfg.enabled:
        return (
            f"listening on {', '.join(remote)} without [access]: anyone on the network "
            "can command the robot"
        )
    usrpwd = cfg.user is not None or (cfg.enabled and cfg.auth == "usrpwd")
    plain = [ep for ep in _remote([*listen, *connect]) if not ep.startswith(("tls/", "quic/"))]
    if usrpwd and plain:
        return (
            f"user/password authentication over {', '.join(plain)}: credentials would travel "
            "without TLS; use tls/ endpoints (and tls_root_ca, tls_certificate, tls_private_key)"
        )
    if cfg.enabled and connect and cfg.router is None:
        return (
            f"[access] enabled with connect = {list(connect)}: links the daemon opens carry "
            "no peer identity, so the ACL denies all traffic on them; let tools connect to the "
            "daemon, or name the fleet router (access.router, auth = 'mtls')"
        )
    if connect and mode != "client" and (cfg.router is not None or cfg.user is not None):
        return (
            f"zenoh.mode = {mode!r} behind a router: use mode = 'client' (two peers that only "
            "reach each other through a router exchange nothing with scouting off, measured)"
        )
    if cfg.enabled and cfg.auth == "mtls":
        plain = [ep for ep in listen if not ep.startswith(("tls/", "quic/"))]
        if plain and mode != "client":
            return (
                f"auth = 'mtls' but {', '.join(plain)} is not tls/: sessions there carry no "
                "certificate and are denied everything"
            )
    return None
