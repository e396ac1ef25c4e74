"""The daemon's Zenoh face: publishers, command subscribers, queryables, liveliness token.

Zenoh callbacks run on Zenoh's threads and must not block (docs/platform-notes.md, Zenoh
sessions): they only parse and enqueue. The control loop drains the queue once per cycle and
answers goal queries itself, then drops the query object so the reply is finalised at once.
"""

from __future__ import annotations

import logging
import math
import queue
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import zenoh
from pydantic import BaseModel, ValidationError

from .access import AccessConfig, access_json5, merge_json5
from .config import ZenohSection
from .messages import (
    SCHEMA_VERSION,
    EstopCmd,
    GoalCmd,
    GoalReply,
    InitialPoseCmd,
    InitialPoseReply,
    StopCmd,
    VelCmd,
)
from .zconf import session_config

log = logging.getLogger(__name__)

TELEMETRY = ("odom", "sonar", "laser", "status", "nav", "map", "path")
LOG_EVERY = 1.0  # s (wall), rate limit for "rejected ..." log lines under a flood


@dataclass
class GoalRequest:
    cmd: GoalCmd
    query: zenoh.Query | None  # None for fire-and-forget puts on cmd/goal


@dataclass
class VelRequest:
    cmd: VelCmd


@dataclass
class StopRequest:
    pass


@dataclass
class EstopRequest:
    engage: bool


@dataclass
class InitialPoseRequest:
    cmd: InitialPoseCmd
    query: zenoh.Query | None  # None for puts on cmd/initial_pose


Request = GoalRequest | VelRequest | StopRequest | EstopRequest | InitialPoseRequest


class PayloadTooLarge(ValueError):
    """Rejected on its length alone, before any copy or decode."""


def _check_size(payload: zenoh.ZBytes | None, limit: int) -> None:
    n = len(payload) if payload is not None else 0  # ZBytes length: no copy
    if n > limit:
        raise PayloadTooLarge(f"payload too large ({n} bytes; limit {limit}, zenoh.max_payload)")


def _parse(model: type[BaseModel], payload: bytes) -> Any:
    text = payload.decode("utf-8", errors="replace").strip()
    return model.model_validate_json(text or "{}")


def _query_goal(query: zenoh.Query, limit: int) -> GoalCmd:
    """Goal from the query payload (JSON), or from selector parameters x=..;y=..;tolerance=..
    (or name=.. for a goal of the given map)."""
    _check_size(query.payload, limit)
    if query.payload is not None and query.payload.to_bytes().strip():
        return _parse(GoalCmd, query.payload.to_bytes())
    text = str(query.parameters)
    if len(text) > limit:
        raise PayloadTooLarge(f"selector too large ({len(text)} chars; limit {limit})")
    params = dict(p.split("=", 1) for p in text.split(";") if "=" in p)
    return GoalCmd.model_validate(params)


def _short(err: ValidationError | ValueError) -> str:
    if isinstance(err, ValidationError):
        return "; ".join(
            f"{'.'.join(str(x) for x in e['loc']) or 'payload'}: {e['msg']}" for e in err.errors()
        )
    return str(err)


def _no_shm() -> dict[str, Any]:
    """No shared memory: with it (1.10 default) a local peer's big puts arrive through its 16 MiB
    /dev/shm pool, mapped into this process (+16 MB RSS after a few 1 MB puts, measured); the
    daemon's messages are small JSON, TCP on loopback is enough."""
    return {"transport": {"shared_memory": {"enabled": False}}}


class ZenohApi:
    """Owns the Zenoh session; ``requests`` is what the loop consumes."""

    def __init__(
        self,
        cfg: ZenohSection,
        prefix: str,
        info: Callable[[], BaseModel],
        access: AccessConfig | None = None,
    ) -> None:
        self.prefix = prefix
        self.requests: queue.SimpleQueue[Request] = queue.SimpleQueue()
        self.bad_commands = 0
        self._bad_log: dict[str, tuple[float, int]] = {}  # key -> (last logged, suppressed)
        self._info = info
        self.max_payload = cfg.max_payload
        conf = session_config(
            mode=cfg.mode,
            listen=cfg.listen,
            connect=cfg.connect,
            multicast_scouting=cfg.multicast_scouting,
            extra=merge_json5(_no_shm(), access_json5(prefix, access) if access else {}),
        )
        self.session = zenoh.open(conf)
        try:
            self._declare()
        except Exception:
            self.session.close()
            raise

    def _declare(self) -> None:
        s, p = self.session, self.prefix
        self._pubs = {
            name: s.declare_publisher(
                f"{p}/{name}",
                encoding=zenoh.Encoding.APPLICATION_JSON.with_schema(
                    f"pioneer.{name}/{SCHEMA_VERSION}"
                ),
                congestion_control=zenoh.CongestionControl.DROP,
            )
            for name in TELEMETRY
        }
        self._subs = [
            s.declare_subscriber(f"{p}/cmd/goal", self._on_goal_put),
            s.declare_subscriber(f"{p}/cmd/vel", self._on_vel),
            s.declare_subscriber(f"{p}/cmd/stop", self._on_stop),
            s.declare_subscriber(f"{p}/cmd/estop", self._on_estop),
            s.declare_subscriber(f"{p}/cmd/initial_pose", self._on_initial_pose_put),
        ]
        self._queryables = [
            s.declare_queryable(f"{p}/goal", self._on_goal_query),
            s.declare_queryable(f"{p}/initial_pose", self._on_initial_pose_query),
            s.declare_queryable(f"{p}/info", self._on_info),
        ]
        self._token = s.liveliness().declare_token(f"{p}/alive")

    # --- callbacks (Zenoh threads: parse, enqueue, return) ---------------------------------

    def _bad(self, key: str, err: ValidationError | ValueError) -> None:
        """Count every bad command; log at most one line per key per LOG_EVERY seconds."""
        self.bad_commands += 1
        now = time.monotonic()
        last, suppressed = self._bad_log.get(key, (-math.inf, 0))
        if now - last < LOG_EVERY:
            self._bad_log[key] = (last, suppressed + 1)
            return
        self._bad_log[key] = (now, 0)
        more = f" (+{suppressed} similar suppressed)" if suppressed else ""
        log.warning("rejected %s: %s%s", key, _short(err), more)

    def _payload(self, sample: zenoh.Sample) -> bytes:
        _check_size(sample.payload, self.max_payload)
        return sample.payload.to_bytes()

    def _on_goal_put(self, sample: zenoh.Sample) -> None:
        try:
            self.requests.put(GoalRequest(_parse(GoalCmd, self._payload(sample)), None))
        except (ValidationError, ValueError) as e:
            self._bad("cmd/goal", e)

    def _on_vel(self, sample: zenoh.Sample) -> None:
        try:
            self.requests.put(VelRequest(_parse(VelCmd, self._payload(sample))))
        except (ValidationError, ValueError) as e:
            self._bad("cmd/vel", e)

    def _on_stop(self, sample: zenoh.Sample) -> None:
        try:
            _parse(StopCmd, self._payload(sample))
        except (ValidationError, ValueError) as e:
            self._bad("cmd/stop", e)  # still stop: a malformed stop is a stop
        self.requests.put(StopRequest())

    def _on_estop(self, sample: zenoh.Sample) -> None:
        try:
            cmd: EstopCmd = _parse(EstopCmd, self._payload(sample))
        except (ValidationError, ValueError) as e:
            self._bad("cmd/estop", e)
            return
        self.requests.put(EstopRequest(cmd.action == "engage"))

    def _on_goal_query(self, query: zenoh.Query) -> None:
        try:
            cmd = _query_goal(query, self.max_payload)
        except (ValidationError, ValueError) as e:
            self._bad("goal", e)
            self.reply_goal(query, GoalReply(accepted=False, reason=f"invalid goal: {_short(e)}"))
            return
        self.requests.put(GoalRequest(cmd, query))

    def _on_initial_pose_put(self, sample: zenoh.Sample) -> None:
        try:
            cmd = _parse(InitialPoseCmd, self._payload(sample))
        except (ValidationError, ValueError) as e:
            self._bad("cmd/initial_pose", e)
            return
        self.requests.put(InitialPoseRequest(cmd, None))

    def _on_initial_pose_query(self, query: zenoh.Query) -> None:
        try:
            _check_size(query.payload, self.max_payload)
            raw = query.payload.to_bytes() if query.payload is not None else b""
            cmd = _parse(InitialPoseCmd, raw)
        except (ValidationError, ValueError) as e:
            self._bad("initial_pose", e)
            why = f"invalid initial pose: {_short(e)}"
            self.reply_initial_pose(query, InitialPoseReply(accepted=False, reason=why))
            return
        self.requests.put(InitialPoseRequest(cmd, query))

    def _on_info(self, query: zenoh.Query) -> None:
        try:
            query.reply(
                query.key_expr,
                self._info().model_dump_json(),
                encoding=zenoh.Encoding.APPLICATION_JSON,
            )
        finally:
            query.drop()

    # --- loop side ---------------------------------------------------------------------------

    def drain(self) -> list[Request]:
        out: list[Request] = []
        while True:
            try:
                out.append(self.requests.get_nowait())
            except queue.Empty:
                return out

    def reply_goal(self, query: zenoh.Query, reply: GoalReply) -> None:
        self._reply(query, "goal", reply)

    def reply_initial_pose(self, query: zenoh.Query, reply: InitialPoseReply) -> None:
        self._reply(query, "initial_pose", reply)

    def _reply(self, query: zenoh.Query, key: str, reply: BaseModel) -> None:
        try:
            query.reply(
                f"{self.prefix}/{key}",
                reply.model_dump_json(),
                encoding=zenoh.Encoding.APPLICATION_JSON,
            )
        except zenoh.ZError as e:
            log.warning("%s reply failed: %s", key, e)
        finally:
            query.drop()  # finalise now, not at the getter's timeout

    def publish(self, name: str, msg: BaseModel, attachment: str | None = None) -> None:
        self._pubs[name].put(msg.model_dump_json(), attachment=attachment)

    def close(self) -> None:
        """Undeclare everything and close the session (mandatory, or exit hangs: platform-notes)."""
        # Answer queries still waiting in the queue so getters don't wait for their timeout.
        for req in self.drain():
            if isinstance(req, GoalRequest) and req.query is not None:
                self.reply_goal(req.query, GoalReply(accepted=False, reason="daemon stopping"))
            elif isinstance(req, InitialPoseRequest) and req.query is not None:
                stop = InitialPoseReply(accepted=False, reason="daemon stopping")
                self.reply_initial_pose(req.query, stop)
        try:
            self._token.undeclare()
            for q in self._queryables:
                q.undeclare()
            for sub in self._subs:
                sub.undeclare()
            for pub in self._pubs.values():
                pub.undeclare()
        except zenoh.ZError as e:
            log.debug("undeclare: %s", e)
        self.session.close()
