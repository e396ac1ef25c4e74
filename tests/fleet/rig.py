"""Real processes for the fleet tests: `python -m bridge.router` and daemons (`python -m bridge run`
over in-process ``sim://`` robots) that connect out to it, plus tool sessions on the router.
Certificates come from ``sim_firmware.lab.certs`` at test time; nothing is committed."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from bridge.access import client_tls_json5, merge_json5
from bridge.zconf import client_config
from sim_firmware.lab.certs import Leaf, TestCA
from sim_firmware.launch import PY, free_port, launch
from tests.bridge.procs import Proc

TIMEOUT = 10.0  # positive waits (return as soon as the event fires)
NEGATIVE_WAIT = 1.0  # bounded wait for something that must NOT happen, after a live control
SCALE = 5.0
# simulated s without a SIP before a daemon calls its link lost: the default 1 s is 0.2 real s at
# SCALE 5, which a loaded 2-core CI box can stall for (the link then drops and a goal is refused)
SIP_TIMEOUT = 5.0


@dataclass
class Pki:
    ca: TestCA
    other: TestCA  # a second CA: its certificates must get nothing
    leaves: dict[str, Leaf]
    foreign: dict[str, Leaf]


def make_pki(root: Path, names: tuple[str, ...]) -> Pki:
    ca, other = TestCA(root / "ca"), TestCA(root / "other", name="other-ca")
    return Pki(ca, other, {n: ca.issue(n) for n in names}, {"op": other.issue("op")})


def toml_value(v: Any) -> str:
    return json.dumps(str(v) if isinstance(v, Path) else v)


def write_toml(path: Path, sections: dict[str, dict[str, Any]]) -> Path:
    lines = []
    for sec, fields in sections.items():
        lines.append(f"[{sec}]")
        lines += [f"{k} = {toml_value(v)}" for k, v in fields.items() if v is not None]
    path.write_text("\n".join(lines) + "\n")
    return path


def start_router(tmp: Path, conf: Path) -> Proc:
    log = tmp / f"router-{time.monotonic_ns()}.log"
    p = launch("router", [PY, "-m", "bridge.router", "--config", str(conf)], log)
    if p.ready(20.0, "ROUTER") is None:
        p.popen.kill()
        raise RuntimeError(f"router did not get ready:\n{log.read_text()}")
    return p


def start_robot(tmp: Path, name: str, conf: Path) -> Proc:
    log = tmp / f"daemon-{name}-{time.monotonic_ns()}.log"
    return launch(name, [PY, "-m", "bridge", "run", "--config", str(conf)], log, stdout=False)


def sim_url(seed: int) -> str:
    return f"sim://office?seed={seed}&time_scale={SCALE:g}"


def wait_log(p: Proc, text: str, timeout: float = 20.0) -> None:
    end = time.monotonic() + timeout
    while text not in p.text():
        if p.popen.poll() is not None or time.monotonic() > end:
            raise AssertionError(f"no {text!r} in {p.log.name}:\n{p.text()[-3000:]}")
        time.sleep(0.02)


def robot_toml(tmp: Path, name: str, ep: str, seed: int, access: dict[str, Any]) -> Path:
    """A daemon config connecting out to the router at ``ep`` as a zenoh client, over an
    in-process ``sim://`` robot."""
    return write_toml(
        tmp / f"{name}.toml",
        {
            "robot": {"name": name, "port": sim_url(seed)},
            "loop": {"time_scale": SCALE},
            "link": {"sip_timeout": SIP_TIMEOUT},
            "zenoh": {"mode": "client", "listen": [], "connect": [ep]},
            "access": access,
        },
    )


def tls_endpoint() -> str:
    return f"tls/localhost:{free_port()}"


def tool_config(
    endpoint: str, pki: Pki, who: str | None, extra: dict[str, Any] | None = None
) -> zenoh.Config:
    """A tool session on the router: with ``who``'s certificate, or only the CA (no client
    certificate); ``extra`` merged in (e.g. usrpwd)."""
    if who is None:
        frag: dict[str, Any] = {
            "transport": {"link": {"tls": {"root_ca_certificate": str(pki.ca.cert)}}}
        }
    elif who.startswith("foreign:"):
        leaf = pki.foreign[who.split(":", 1)[1]]
        frag = client_tls_json5(pki.other.cert, leaf.cert, leaf.key)
    else:
        leaf = pki.leaves[who]
        frag = client_tls_json5(pki.ca.cert, leaf.cert, leaf.key)
    return client_config([endpoint], mode="client", auth=merge_json5(frag, extra or {}))


@dataclass
class Inbox:
    """What subscriber callbacks saw (key, payload), with blocking waits."""

    items: list[tuple[str, str]] = field(default_factory=list)
    cond: threading.Condition = field(default_factory=threading.Condition)

    def add(self, sample: zenoh.Sample) -> None:
        with self.cond:
            self.items.append((str(sample.key_expr), sample.payload.to_string()))
            self.cond.notify_all()

    def wait(self, pred: Callable[[list[tuple[str, str]]], bool], timeout: float) -> bool:
        with self.cond:
            return self.cond.wait_for(lambda: pred(self.items), timeout)

    def keys(self) -> set[str]:
        with self.cond:
            return {k for k, _ in self.items}


def status_of(inbox: Inbox, prefix: str) -> dict[str, Any] | None:
    with inbox.cond:
        for k, v in reversed(inbox.items):
            if k == f"{prefix}/status":
                return json.loads(v)  # type: ignore[no-any-return]
    return None


def linked(inbox: Inbox, prefix: str) -> bool:
    """The robot's latest status says its robot link is up and a SIP has come in (battery
    known): a goal before that is refused."""
    st = status_of(inbox, prefix)
    return st is not None and st.get("link") == "connected" and st.get("battery_v") is not None


def goal(s: zenoh.Session, prefix: str, x: float, timeout: float = 3.0) -> list[dict[str, Any]]:
    """Replies of the goal queryable (empty: nothing answered: refused, or not delivered)."""
    body = json.dumps({"x": x, "y": 0.0})
    out = []
    for r in s.get(f"{prefix}/goal", payload=body, timeout=timeout):
        if r.ok is not None:
            out.append(json.loads(r.ok.payload.to_string()))
    return out
