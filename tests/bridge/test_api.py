"""Zenoh API layer with real sessions on loopback (peer, scouting off, explicit endpoints)."""

from __future__ import annotations

import json
import queue
import threading
import time
from collections.abc import Callable

import zenoh

from bridge.api import EstopRequest, GoalRequest, StopRequest, VelRequest, ZenohApi
from bridge.config import ZenohSection
from bridge.messages import GoalReply, Info, Odom, Versions


def _info() -> Info:
    v = Versions(bridge="t", schema_version="1.0", zenoh="1", python="3")
    return Info(
        name="t1",
        key_prefix="pioneer/t1",
        robot=None,
        robot_params=None,
        versions=v,
        config={},
        keys={},
    )


def _wait(pred: Callable[[], bool], timeout: float = 5.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.005)
    return False


def _collect(api: ZenohApi, acc: list[object]) -> int:
    acc.extend(api.drain())
    return len(acc)


def test_api_round_trip(endpoint: str, client_factory: Callable[[str], zenoh.Session]) -> None:
    api = ZenohApi(ZenohSection(listen=[endpoint]), "pioneer/t1", _info)
    try:
        c = client_factory(endpoint)
        got: queue.SimpleQueue[zenoh.Sample] = queue.SimpleQueue()
        sub = c.declare_subscriber("pioneer/t1/odom", got.put)
        alive = c.liveliness().get("pioneer/t1/alive", timeout=2.0)
        assert [str(r.ok.key_expr) for r in alive if r.ok] == ["pioneer/t1/alive"]

        # telemetry
        assert _wait(lambda: api._pubs["odom"].matching_status.matching)
        api.publish("odom", Odom(t=1.0, x=1, y=2, theta=0.5, v=0.1, w=0.0))
        s = got.get(timeout=5)
        assert Odom.model_validate_json(s.payload.to_bytes()).y == 2
        assert str(s.encoding).startswith("application/json")

        # commands: valid ones queue up, invalid ones are counted and dropped
        c.put("pioneer/t1/cmd/vel", json.dumps({"v": 0.2, "w": 0.1}))
        c.put("pioneer/t1/cmd/vel", "not json")
        c.put("pioneer/t1/cmd/stop", b"")
        c.put("pioneer/t1/cmd/estop", json.dumps({"action": "engage"}))
        c.put("pioneer/t1/cmd/estop", json.dumps({"action": "maybe"}))
        c.put("pioneer/t1/cmd/goal", json.dumps({"x": 1, "y": 2}))
        reqs: list[object] = []
        assert _wait(lambda: _collect(api, reqs) >= 4)
        by_type = {type(r): r for r in reqs}  # order across keys is not guaranteed
        assert len(reqs) == 4 and set(by_type) == {
            VelRequest,
            StopRequest,
            EstopRequest,
            GoalRequest,
        }
        vel, est, goal = by_type[VelRequest], by_type[EstopRequest], by_type[GoalRequest]
        assert isinstance(vel, VelRequest) and vel.cmd.v == 0.2
        assert isinstance(est, EstopRequest) and est.engage
        assert isinstance(goal, GoalRequest) and goal.query is None
        assert _wait(lambda: api.bad_commands == 2)

        # goal queryable: the loop answers; the getter gets its reply right away
        replies: queue.SimpleQueue[GoalReply] = queue.SimpleQueue()

        def ask(payload: str) -> None:
            for r in c.get("pioneer/t1/goal", payload=payload, timeout=5.0):
                assert r.ok is not None
                replies.put(GoalReply.model_validate_json(r.ok.payload.to_bytes()))

        th = threading.Thread(target=ask, args=(json.dumps({"x": 5, "y": 5.5}),))
        t0 = time.monotonic()
        th.start()
        pending: list[object] = []
        assert _wait(lambda: _collect(api, pending) >= 1)
        req = pending[0]
        assert isinstance(req, GoalRequest) and req.cmd.x == 5 and req.query is not None
        api.reply_goal(req.query, GoalReply(accepted=True, id="g1"))
        th.join(5)
        assert replies.get(timeout=1).id == "g1"
        assert time.monotonic() - t0 < 1.0  # not held until the getter's timeout

        ask(json.dumps({"x": "far"}))  # invalid: rejected by the callback itself
        bad = replies.get(timeout=1)
        assert not bad.accepted and "invalid goal" in (bad.reason or "")

        info = [r.ok for r in c.get("pioneer/t1/info", timeout=5.0) if r.ok]
        assert Info.model_validate_json(info[0].payload.to_bytes()).name == "t1"
        sub.undeclare()
    finally:
        t0 = time.monotonic()
        api.close()
        assert time.monotonic() - t0 < 2.0
