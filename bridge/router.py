"""`pioneer-router`: the fleet's Zenoh router, enforcing the access policy for every robot.

Robots connect *out* to it (``zenoh.mode = "client"``, ``zenoh.connect = ["tls/router:7447"]``),
operators and viewers connect to it too, and the router's access control decides what passes
(docs/fleet.md). The config is one TOML file::

    [router]
    listen = ["tls/0.0.0.0:7447"]
    key_root = "pioneer"             # robot r lives under pioneer/r
    robots = ["pioneer1", "pioneer2"] # a robot's user name / certificate CN is its name
    require_tls = true                # refuse a listen endpoint that is not tls/ or quic/

    [access]                          # the daemon's [access] keys (bridge/access.py)
    auth = "mtls"                     # or "usrpwd" (users_file), over TLS
    operators = ["alice"]
    viewers = ["bob"]
    tls_root_ca = "/etc/pioneer-router/ca.pem"
    tls_certificate = "/etc/pioneer-router/router.pem"
    tls_private_key = "/etc/pioneer-router/router.key"

Policy (default deny; ``<r>`` is each robot, ``<root>`` the key root), checked on the router's
faces: *ingress* from operators ``put``/``delete`` on ``<root>/*/cmd/**`` and ``query`` on
``<root>/*/goal``; from operators and viewers subscriber/liveliness declarations on
``<root>/**`` and ``query`` on ``<root>/*/info``; *egress* to them of telemetry, replies and
declarations on ``<root>/**``. From robot ``<r>`` *ingress* of its publications, replies and
declarations on ``<root>/<r>/**`` only; *egress* to it of ``put``/``delete`` on
``<root>/<r>/cmd/**``, ``query`` on ``<root>/<r>/goal`` and ``<root>/<r>/info``, and of
subscriber declarations on ``<root>/**`` (so its publishers see wildcard subscribers; without
that a tool subscribing ``pioneer/*/odom`` receives nothing, measured with 1.10.2).

``pioneer-router --print-config`` prints the zenoh config (JSON, valid JSON5) for a stock
``zenohd -c``; it holds paths only: the router itself has no password (a ``password`` key would
be printed as ``"<redacted>"``).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .access import (
    DAEMON_OUT,
    OPERATOR_IN,
    OPERATOR_QUERY,
    READER_IN,
    AccessConfig,
    _check_prefix,
    acl_section,
    read_users,
    role_policies,
    tls_json5,
)
from .config import ConfigError, LogSection, _format_errors, read_toml

log = logging.getLogger("bridge.router")

SECURE = ("tls/", "quic/")
READY = "ROUTER"  # stdout ready line: "ROUTER <endpoint> ..."


class RouterSection(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    listen: list[str] = Field(
        default_factory=lambda: ["tls/0.0.0.0:7447"], description="zenoh listen endpoints"
    )
    key_root: str = Field(default="pioneer", description="robot r publishes under key_root/r")
    robots: list[str] = Field(
        default_factory=list, description="robot names = their user names / certificate CNs"
    )
    require_tls: bool = Field(default=True, description="refuse listen endpoints not tls/quic")
    multicast_scouting: bool = False

    @field_validator("key_root")
    @classmethod
    def _root(cls, v: str) -> str:
        _check_prefix(v)
        return v

    @field_validator("robots")
    @classmethod
    def _robots(cls, v: list[str]) -> list[str]:
        for name in v:
            if not name or "/" in name or "*" in name or name != name.strip() or ":" in name:
                raise ValueError(f"robot name {name!r} must be one key chunk (no / * :)")
        if len(set(v)) != len(v):
            raise ValueError("robot names repeat")
        return v

    @field_validator("listen")
    @classmethod
    def _endpoints(cls, v: list[str]) -> list[str]:
        if not v:
            raise ValueError("the router needs at least one listen endpoint")
        for ep in v:
            if "/" not in ep:
                raise ValueError(f"endpoint {ep!r} must look like proto/address")
        return v


class RouterConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    router: RouterSection = RouterSection()
    access: AccessConfig
    log: LogSection = LogSection()

    @model_validator(mode="after")
    def _policy(self) -> RouterConfig:
        a, r = self.access, self.router
        if not a.enabled:
            raise ValueError("access.enabled = false: the router exists to enforce the ACL")
        if a.user is not None or a.router is not None:
            raise ValueError("access.user / access.router are daemon keys, not router keys")
        if not r.robots:
            raise ValueError("router.robots is empty: no robot could publish")
        clash = sorted(set(r.robots) & (set(a.operators) | set(a.viewers)))
        if clash:
            raise ValueError(f"robots may not also be operators or viewers: {', '.join(clash)}")
        if r.require_tls:
            plain = [ep for ep in r.listen if not ep.startswith(SECURE)]
            if plain:
                raise ValueError(
                    f"require_tls: {', '.join(plain)} is not tls/ (set require_tls = false "
                    "only on a trusted network: passwords would travel in the clear)"
                )
        secure = [ep for ep in r.listen if ep.startswith(SECURE)]
        if secure and a.tls_certificate is None:
            raise ValueError(
                f"{', '.join(secure)} needs access.tls_certificate and tls_private_key"
            )
        return self


def load_router_config(path: str | Path) -> RouterConfig:
    data = read_toml(path, RouterConfig)
    try:
        return RouterConfig.model_validate(data)
    except ValidationError as e:
        raise ConfigError(_format_errors(e, str(path))) from None


def _rule(rid: str, messages: Sequence[str], flow: str, keys: Sequence[str]) -> dict[str, Any]:
    return {
        "id": rid,
        "messages": list(messages),
        "flows": [flow],
        "permission": "allow",
        "key_exprs": list(keys),
    }


def router_acl_json5(
    root: str,
    robots: Sequence[str],
    operators: Sequence[str],
    viewers: Sequence[str],
    field: str,
) -> dict[str, Any]:
    """The router's ``access_control`` (``field``: "usernames" or "cert_common_names").
    Empty subject lists would be wildcards in Zenoh, so a role without names is left out."""
    _check_prefix(root)
    rules = [
        _rule("operator-cmd", OPERATOR_IN, "ingress", [f"{root}/*/cmd/**"]),
        _rule("operator-goal", OPERATOR_QUERY, "ingress", [f"{root}/*/goal"]),
        _rule("reader-subscribe", READER_IN, "ingress", [f"{root}/**"]),
        _rule("reader-info", ["query"], "ingress", [f"{root}/*/info"]),
        _rule("reader-out", DAEMON_OUT, "egress", [f"{root}/**"]),
        _rule(
            "robot-declarations",
            ["declare_subscriber", "declare_liveliness_subscriber"],
            "egress",
            [f"{root}/**"],
        ),
    ]
    subjects, policies = role_policies(
        field, operators, viewers, ["reader-subscribe", "reader-info", "reader-out"]
    )
    for n in robots:
        p = f"{root}/{n}"
        rules += [
            _rule(f"robot-{n}-out", DAEMON_OUT, "ingress", [f"{p}/**"]),
            _rule(f"robot-{n}-cmd", OPERATOR_IN, "egress", [f"{p}/cmd/**"]),
            _rule(f"robot-{n}-query", ["query"], "egress", [f"{p}/goal", f"{p}/info"]),
        ]
        subjects.append({"id": f"robot-{n}", field: [n]})
        policies.append(
            {
                "id": f"robot-{n}",
                "rules": [f"robot-{n}-out", f"robot-{n}-cmd", f"robot-{n}-query"],
                "subjects": [f"robot-{n}"],
            }
        )
    if robots:
        subjects.append({"id": "robots", field: sorted(robots)})
        policies.append({"id": "robots", "rules": ["robot-declarations"], "subjects": ["robots"]})
    return acl_section(rules, subjects, policies)


def router_json5(cfg: RouterConfig) -> dict[str, Any]:
    """The whole zenoh config of the router (files checked here; ValueError names the file)."""
    a, r = cfg.access, cfg.router
    transport: dict[str, Any] = tls_json5(a, mtls=a.auth == "mtls")
    if a.auth == "usrpwd":
        assert a.users_file is not None
        known = set(read_users(a.users_file))
        unknown = sorted((set(a.operators) | set(a.viewers) | set(r.robots)) - known)
        if unknown:
            raise ValueError(f"not in users_file {a.users_file}: {', '.join(unknown)}")
        transport["auth"] = {"usrpwd": {"dictionary_file": str(a.users_file.resolve())}}
        field = "usernames"
    else:
        field = "cert_common_names"
    return {
        "mode": "router",
        "listen": {"endpoints": list(r.listen)},
        "connect": {"endpoints": []},
        "scouting": {
            "multicast": {"enabled": r.multicast_scouting},
            "gossip": {"enabled": r.multicast_scouting},
        },
        "transport": transport,
        "access_control": router_acl_json5(r.key_root, r.robots, a.operators, a.viewers, field),
    }


def redacted(doc: Any) -> Any:
    """``doc`` with every ``password`` value replaced (for printing and logs)."""
    if isinstance(doc, Mapping):
        return {k: "<redacted>" if k == "password" else redacted(v) for k, v in doc.items()}
    if isinstance(doc, list):
        return [redacted(v) for v in doc]
    return doc


class Router:
    """A zenoh router session opened from ``cfg``; ``close()`` (or ``with``) ends it."""

    def __init__(self, cfg: RouterConfig) -> None:
        import zenoh

        from .zconf import session_config

        doc = router_json5(cfg)
        r = cfg.router
        extra = {k: v for k, v in doc.items() if k in ("transport", "access_control")}
        conf = session_config(
            mode="router",
            listen=r.listen,
            multicast_scouting=r.multicast_scouting,
            extra=extra,
        )
        self.session = zenoh.open(conf)

    def close(self) -> None:
        self.session.close()

    def __enter__(self) -> Router:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def build_parser() -> argparse.ArgumentParser:
    from .version import add_version_flag

    ap = argparse.ArgumentParser(
        prog="pioneer-router",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--config", required=True, metavar="FILE", help="router TOML file")
    ap.add_argument(
        "--print-config",
        action="store_true",
        help="print the zenoh config (JSON5 for zenohd -c) and exit; passwords redacted",
    )
    ap.add_argument("--check", action="store_true", help="validate the config and its files")
    add_version_flag(ap)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    from .client_auth import stop_on_signals
    from .logsetup import setup_logging
    from .sdnotify import Notifier

    args = build_parser().parse_args(argv)
    try:
        cfg = load_router_config(args.config)
        doc = router_json5(cfg)
    except (ConfigError, ValueError) as e:
        print(f"pioneer-router: {e}", file=sys.stderr)
        return 2
    if args.print_config:
        print(json.dumps(redacted(doc), indent=2))
        return 0
    if args.check:
        print(f"{args.config}: OK ({len(cfg.router.robots)} robots, auth {cfg.access.auth})")
        return 0
    setup_logging(cfg.log.level)
    import zenoh

    stop = stop_on_signals()
    notifier = Notifier()
    try:
        router = Router(cfg)
    except zenoh.ZError as e:
        from .cli import zenoh_error_text

        log.error("%s", zenoh_error_text(e, cfg.router.listen))
        return 1
    with router:
        a = cfg.access
        log.info(
            "pioneer-router listening on %s (%s); robots %s, operators %s, viewers %s",
            cfg.router.listen,
            a.auth,
            cfg.router.robots,
            a.operators,
            a.viewers,
        )
        print(f"{READY} {' '.join(cfg.router.listen)}", flush=True)
        notifier.ready("routing")
        interval = 1.0
        while not stop.wait(interval):
            notifier.tick()
        notifier.stopping()
        log.info("stopping")
    return 0


if __name__ == "__main__":
    sys.exit(main())
