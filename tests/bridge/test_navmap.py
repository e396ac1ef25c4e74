"""The daemon with a given map (``--map`` / ``nav.map``, issue 11), in this process over
``sim://`` with the emulator on the same ``.map`` file: goals by a Cairn's name reached on the
emulator's TRUE pose, ``cmd/initial_pose`` moving the MCL estimate, ``<p>/map`` and ``<p>/path``
arriving, validating and decoding; a malformed map refused at ``run`` and ``check-config`` with
its line."""

from __future__ import annotations

import base64
import itertools
import json
import math
import queue
import re
import statistics
import subprocess
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from bridge.config import ConfigError, load_config
from bridge.loop import Daemon
from bridge.maptelemetry import MapTelemetry, decode_grid, encode_grid, merged_crop
from bridge.messages import (
    GoalCmd,
    GoalReply,
    InitialPoseCmd,
    InitialPoseReply,
    MapMsg,
    PathMsg,
    all_schemas,
)
from bridge.navmap import MapContext, MapError, load_nav_map
from control.occupancy import OccupancyGrid
from control.planned import PlannedNavigator
from protocol import params_for
from sim_firmware.launch import free_port
from sim_firmware.world import load_world, map_text

from .procs import Watcher, watcher

K = 5.0  # simulated seconds per wall second (in-process: emulator and daemon share the GIL)
# the paper's goal, and one in the corridor short of the obstacle box ([2, 3.5] x [-0.45, -0.05])
GOALS = {"Goal1": (5.0, 5.5, 0.0), "Corridor": (1.5, 0.3, 0.0)}


def office_map(tmp: Path) -> Path:
    """The bundled office world written as a MobileRobots .map (home at the start)."""
    p = tmp / "office.map"
    p.write_text(map_text(load_world("office"), GOALS))
    return p


@dataclass
class MapDaemon:
    daemon: Daemon
    w: Watcher
    maps: queue.SimpleQueue[bytes]
    paths: queue.SimpleQueue[bytes]

    def true_pose(self) -> tuple[float, float, float]:
        port = self.daemon.link._port
        assert port is not None
        pose: tuple[float, float, float] = port.firmware.robot.true_pose  # type: ignore[attr-defined]
        return pose

    def query(self, key: str, body: dict[str, object]) -> bytes:
        for r in self.w.session.get(f"pioneer/t1/{key}", payload=json.dumps(body), timeout=5.0):
            assert r.ok is not None
            return r.ok.payload.to_bytes()
        raise AssertionError(f"no reply on {key}")


@pytest.fixture
def mapd(tmp_path: Path) -> Iterator[MapDaemon]:
    mp = office_map(tmp_path)
    ep = f"tcp/127.0.0.1:{free_port()}"
    cfg = load_config(
        environ={},
        cli={
            "robot": {"port": f"sim://{mp}?seed=1&time_scale={K:g}", "name": "t1"},
            "zenoh": {"listen": [ep]},
            "loop": {"time_scale": K},
            # in-process the emulator's thread shares the GIL (and 2 busy cores) with the
            # daemon: a 0.2 s wall stall at K = 5 must not count as a link loss here
            "link": {"sip_timeout": 5.0},
            "nav": {"map": str(mp)},  # implies nav.mode = planned
        },
    )
    assert cfg.nav.mode == "planned"
    d = Daemon(cfg)
    t = threading.Thread(target=d.run, name="daemon", daemon=True)
    t.start()
    maps: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    paths: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    try:
        with watcher(ep, "pioneer/t1") as w:
            subs = [
                w.session.declare_subscriber(
                    "pioneer/t1/map", lambda s: maps.put(s.payload.to_bytes())
                ),
                w.session.declare_subscriber(
                    "pioneer/t1/path", lambda s: paths.put(s.payload.to_bytes())
                ),
            ]
            w.wait_for(
                lambda w: w.status.link == "connected" and "odom" in w.latest, 20, "connected"
            )
            yield MapDaemon(d, w, maps, paths)
            for s in subs:
                s.undeclare()
    finally:
        d.stop_event.set()
        t.join(10)
    assert not t.is_alive()


def _drain(q: queue.SimpleQueue[bytes]) -> list[bytes]:
    out = []
    while True:
        try:
            out.append(q.get_nowait())
        except queue.Empty:
            return out


def test_goal_by_cairn_name_is_reached_on_the_true_pose_with_map_and_path(
    mapd: MapDaemon,
) -> None:
    w = mapd.w
    # a 0.30 m tolerance for the claim (the true pose is still held to 0.25 m below): in this
    # daemon MCL's cloud ends with an sd of 0.040-0.069 m (the lab harness, same map and goal:
    # 0.033-0.039 m; left open), so at 0.25 m the 3-sigma bound (0.05 m + 3 sd) crosses the
    # tolerance in some runs and the honest outcome is reached_uncertain; the claim's rule has
    # tests of its own
    rep = GoalReply.model_validate_json(mapd.query("goal", {"name": "Goal1", "tolerance": 0.3}))
    assert rep.accepted and rep.id and rep.name == "Goal1"
    assert (rep.x, rep.y) == (5.0, 5.5)  # the Cairn's pose, mm -> m
    w.wait_for(lambda w: w.nav.state == "navigating", 5, "navigating")
    assert w.nav.goal is not None and (w.nav.goal.x, w.nav.goal.y) == (5.0, 5.5)
    # the path left (the progress bar's measure): at least the straight line, and the office
    # route (out along the corridor, then back to the goal room) is much longer than it
    w.wait_for(lambda w: w.nav.path_remaining is not None, 10, "path_remaining")
    assert w.nav.path_remaining is not None and w.nav.distance is not None
    assert w.nav.path_remaining >= w.nav.distance - 0.05
    assert w.nav.path_remaining > 1.5 * w.nav.distance
    w.wait_for(
        lambda w: w.nav.last_result is not None and w.nav.last_result.id == rep.id,
        150 / K + 20,
        "goal ended",
    )
    res = w.nav.last_result
    assert res is not None and res.outcome == "reached", res
    x, y, _ = mapd.true_pose()
    assert math.hypot(x - 5.0, y - 5.5) <= 0.25, (x, y)  # judged by the emulator's truth
    # localisation on the map: MCL's pose and covariance, also now that the goal has ended
    w.wait_for(lambda w: w.nav.state == "idle" and w.nav.pose is not None, 5, "idle pose")
    nav = w.nav
    assert nav.localizer == "mcl" and nav.pose is not None and nav.pose_cov is not None
    assert math.hypot(nav.pose[0] - x, nav.pose[1] - y) < 0.15
    assert nav.pose_sigma is not None and 0.0 < nav.pose_sigma < 0.2

    # <p>/path: the planned path towards the goal (map frame), then an empty one at the end
    paths: list[PathMsg] = []
    # the cleared path is published after nav, in the same cycle: wait for it
    while not (any(p.goal_id == rep.id for p in paths) and paths[-1].goal_id is None):
        paths.append(PathMsg.model_validate_json(mapd.paths.get(timeout=5.0)))
    planned = [p for p in paths if p.goal_id == rep.id and p.points]
    assert planned, paths
    first = planned[0]
    assert first.frame == "map" and first.goal == [5.0, 5.5]
    end = first.points[-1]
    assert math.hypot(end[0] - 5.0, end[1] - 5.5) < 0.15  # the path ends at the goal
    # it goes round the corridor's end: up the T-junction, not through the wall at y = 0.7
    assert max(p[0] for p in first.points) > 7.0
    assert paths[-1].goal_id is None and paths[-1].points == []
    # <p>/map: a grid with the map's walls, at most once a simulated second
    raw = _drain(mapd.maps)
    maps = [MapMsg.model_validate_json(b) for b in raw]
    assert len(maps) >= 3
    ts = [m.t for m in maps]
    assert min(b - a for a, b in itertools.pairwise(ts)) >= 1.0 - 1e-6
    m = maps[-1]
    assert m.frame == "map" and m.source == "map+sonar" and m.resolution == 0.05
    cells = decode_grid(m)
    assert cells.shape == (m.height, m.width)

    def cell(px: float, py: float) -> int:
        return int(
            cells[math.floor((py - m.origin_y) / 0.05), math.floor((px - m.origin_x) / 0.05)]
        )

    assert cell(2.0, 0.7 + 0.01) >= 90  # the corridor's north wall (a LINES segment)
    # the corridor ahead of the start, seen free by the sonars (a phantom arc may mark a cell)
    corridor = [cell(0.3 + 0.05 * k, 0.0) for k in range(24)]
    assert statistics.median(corridor) < 30, corridor
    assert (cells == 255).any()  # parts of the map's box the sonars never saw


def test_unknown_goal_names_and_bad_goals_are_refused_clearly(mapd: MapDaemon) -> None:
    rep = GoalReply.model_validate_json(mapd.query("goal", {"name": "Kitchen"}))
    assert not rep.accepted
    assert rep.reason is not None and "unknown goal 'Kitchen'" in rep.reason
    assert "'Goal1'" in rep.reason and "'Corridor'" in rep.reason  # the names it knows
    both = GoalReply.model_validate_json(mapd.query("goal", {"name": "Goal1", "x": 1, "y": 2}))
    assert not both.accepted and both.reason is not None and "not both" in both.reason
    # pioneer-goal --goal NAME, from home, at the default 0.25 m tolerance: follows the named
    # goal to the end, arriving. The goal is passed at an angle a few cm outside the arrival
    # radius; the final approach turns the robot into it (control/README.md, round 6). The
    # claim is the honest one for MCL's sigma at that moment (about 0.07 m): "reached" (exit
    # 0), or, when distance + 3 sigma lands a few mm past 0.25 m (1 run in 8, the daemon in
    # real time), "reached_uncertain" (exit 1); anything else (timeout, unreachable) fails
    ep = mapd.daemon.cfg.zenoh.listen[0]
    cli = subprocess.run(
        [sys.executable, "-m", "bridge.goal_cli", "--goal", "Corridor", "--name", "t1",
         "--connect", ep, "--wait", str(60 / K + 10)],
        capture_output=True, text=True, timeout=60 / K + 30,
    )  # fmt: skip
    end = re.search(r"goal \w+: (\w+)", cli.stdout)
    assert end is not None, cli.stdout + cli.stderr
    assert (cli.returncode, end.group(1)) in {(0, "reached"), (1, "reached_uncertain")}, (
        cli.stdout + cli.stderr
    )
    assert "accepted: 'Corridor' (1.5, 0.3) tolerance 0.25 m" in cli.stdout
    # a goal in map coordinates still works beside the names
    ok = GoalReply.model_validate_json(mapd.query("goal", {"x": 1.0, "y": 0.0}))
    assert ok.accepted and (ok.x, ok.y) == (1.0, 0.0) and ok.name is None
    # selector form: pioneer/t1/goal?name=Corridor
    for r in mapd.w.session.get("pioneer/t1/goal?name=Corridor", timeout=5.0):
        assert r.ok is not None
        sel = GoalReply.model_validate_json(r.ok.payload.to_bytes())
        assert sel.accepted and (sel.x, sel.y) == (1.5, 0.3) and sel.name == "Corridor"


def test_initial_pose_reinitialises_the_estimate(mapd: MapDaemon) -> None:
    w = mapd.w
    w.wait_for(lambda w: w.nav.pose is not None, 5, "MCL pose while idle")
    assert w.nav.pose is not None and math.hypot(w.nav.pose[0], w.nav.pose[1]) < 0.2  # home
    body = {"x": 1.5, "y": 0.3, "theta": 0.2, "sigma_x": 0.05, "sigma_y": 0.05, "sigma_theta": 0.02}
    rep = InitialPoseReply.model_validate_json(mapd.query("initial_pose", body))
    assert rep.accepted and rep.pose == [1.5, 0.3, 0.2] and rep.sigma == [0.05, 0.05, 0.02]

    def moved(w: Watcher) -> bool:  # the particles are all there; the sonar update that
        # follows may pull y towards the corridor's middle, x along it is ambiguous
        p = w.nav.pose
        return p is not None and abs(p[0] - 1.5) < 0.1 and abs(p[1] - 0.3) < 0.2

    w.wait_for(moved, 5, "the estimate at the initial pose")
    assert w.nav.pose is not None and abs(w.nav.pose[2] - 0.2) < 0.1
    # bad input: a clear reply, counted, and the daemon carries on
    bad = InitialPoseReply.model_validate_json(mapd.query("initial_pose", {"x": 1, "y": 2}))
    assert not bad.accepted and bad.reason is not None and "theta" in bad.reason
    neg = {"x": 0, "y": 0, "theta": 0, "sigma_x": -1}
    assert not InitialPoseReply.model_validate_json(mapd.query("initial_pose", neg)).accepted
    before = w.status.errors.bad_commands
    w.put("cmd/initial_pose", {"x": "left"})
    w.wait_for(lambda w: w.status.errors.bad_commands > before, 5, "bad put counted")
    # the put form: back home, default spread
    w.put("cmd/initial_pose", {"x": 0.0, "y": 0.0, "theta": 0.0})
    w.wait_for(
        lambda w: w.nav.pose is not None and math.hypot(w.nav.pose[0], w.nav.pose[1]) < 0.3,
        5,
        "the estimate back home",
    )
    assert w.status.link == "connected"


# --- without a process: the pieces ------------------------------------------------------------


def test_without_a_map_names_and_initial_poses_are_refused() -> None:
    ctx = MapContext(None, "planned")
    why = ctx.goal_xy(GoalCmd(name="Goal1"))
    assert isinstance(why, str) and "needs a map" in why
    assert ctx.goal_xy(GoalCmd(x=1.0, y=2.0)) == (1.0, 2.0)
    r = ctx.initial_pose(InitialPoseCmd(x=0, y=0, theta=0), None)
    assert not r.accepted and r.reason is not None and "no map" in r.reason


def test_map_config_implies_planned_and_refuses_paper(tmp_path: Path) -> None:
    mp = office_map(tmp_path)
    assert load_config(environ={}, cli={"nav": {"map": str(mp)}}).nav.mode == "planned"
    with pytest.raises(ConfigError, match=r"nav\.map needs mode = .planned."):
        load_config(environ={}, cli={"nav": {"map": str(mp), "mode": "paper"}})
    nm = load_nav_map(mp)
    assert nm.home == (0.0, 0.0, 0.0) and set(nm.goals) == set(GOALS)
    assert nm.goal_named("Goal1") == (5.0, 5.5)
    # a project world JSON loads too: its start is the home, its goal the goal named "goal"
    wj = load_nav_map(Path(__file__).parents[2] / "sim_firmware" / "worlds" / "office.json")
    assert wj.home == (0.0, 0.0, 0.0) and wj.goal_named("goal") == (5.0, 5.5)
    with pytest.raises(MapError, match="cannot read map"):
        load_nav_map(tmp_path / "missing.map")


def _bad_map(tmp: Path) -> Path:
    """The office map with its fourth LINES row broken."""
    lines = office_map(tmp).read_text().splitlines()
    lines[lines.index("LINES") + 4] = "1000 700 x 700"
    bad = tmp / "bad.map"
    bad.write_text("\n".join(lines) + "\n")
    return bad


def test_malformed_map_refused_at_run_and_check_config_with_its_line(tmp_path: Path) -> None:
    bad = _bad_map(tmp_path)
    lineno = bad.read_text().splitlines().index("1000 700 x 700") + 1
    want = f"{bad}:{lineno}: expected a line 'x1 y1 x2 y2' (mm)"
    ep = f"tcp/127.0.0.1:{free_port()}"
    run = subprocess.run(
        [sys.executable, "-m", "bridge", "run", "--map", str(bad), "--port", "sim://office",
         "--listen", ep],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert run.returncode == 2, run.stderr
    assert want in run.stderr and "Traceback" not in run.stderr
    toml = tmp_path / "bridge.toml"
    toml.write_text(f'[nav]\nmap = "{bad}"\n')
    chk = subprocess.run(
        [sys.executable, "-m", "bridge", "check-config", str(toml)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert chk.returncode == 2 and want in chk.stderr
    toml.write_text(f'[nav]\nmap = "{office_map(tmp_path)}"\n')
    good = subprocess.run(
        [sys.executable, "-m", "bridge", "check-config", str(toml)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert good.returncode == 0 and "20 lines, 0 points, 2 goals" in good.stdout


def test_grid_encoding_round_trip_merge_and_rate_limit() -> None:
    sonars = params_for("p3dx-sh").sonars
    grid = OccupancyGrid(sonars, "cone", centre=(0.0, 0.0))
    mapg = OccupancyGrid(sonars, "cone", centre=(0.0, 0.0))
    assert merged_crop(grid, mapg) is None  # nothing written yet
    mapg.add_segments(np.array([[0.0, 1.0, 2.0, 1.0]]))
    for _ in range(5):  # no echoes: each sweep clears around the robot (l_free -0.35)
        grid.update((0.0, 0.0, math.pi / 2), [5.0] * 16)
    crop = merged_crop(grid, mapg)
    assert crop is not None
    lo, x0, y0 = crop
    msg = MapMsg(
        t=0.0, frame="map", origin_x=x0, origin_y=y0, resolution=0.05, width=lo.shape[1],
        height=lo.shape[0], data=base64.b64encode(encode_grid(lo)).decode(),
        source="map+sonar",
    )  # fmt: skip
    cells = decode_grid(msg)
    r, c = math.floor((1.0 - y0) / 0.05), math.floor((1.0 - x0) / 0.05)
    assert cells[r, c] >= 95  # the map's wall: log-odds l_max
    r0, c0 = math.floor((0.0 - y0) / 0.05), math.floor((0.3 - x0) / 0.05)
    assert cells[r0, c0] < 20  # cleared by the no-echo sweeps: log-odds -1.75, p = 15 %
    assert (cells == 255).any() and set(np.unique(cells)) <= set(range(101)) | {255}

    nav = PlannedNavigator(sonar_poses=sonars, map_data=load_nav_map_text())
    nav.track([5.0] * 16, (0.0, 0.0, 0.0), 0.1)
    mt = MapTelemetry("map")
    first = mt.map_msg(nav, 10.0)
    assert first is not None and first.source == "map+sonar"
    assert mt.map_msg(nav, 10.5) is None  # within the second
    assert mt.map_msg(nav, 11.5) is None  # a second later, but nothing changed
    nav.track([0.8] * 16, (0.0, 0.0, 0.0), 0.1)  # echoes all round: the grid changes
    assert mt.map_msg(nav, 11.6) is not None


def load_nav_map_text() -> object:
    from control.mapfile import parse_map

    return parse_map("2D-Map\nLINES\n-2000 1000 2000 1000\n-2000 -1000 2000 -1000\n")


def test_schema_lists_the_map_keys() -> None:
    doc = all_schemas()
    keys = doc["keys"]
    assert isinstance(keys, dict)
    assert keys["map"]["model"] == "MapMsg" and keys["path"]["model"] == "PathMsg"
    assert keys["cmd/initial_pose"]["model"] == "InitialPoseCmd"
    assert keys["initial_pose"]["role"].endswith("InitialPoseReply (needs nav.map)")
    models = doc["models"]
    assert isinstance(models, dict)
    assert {"MapMsg", "PathMsg", "InitialPoseCmd", "InitialPoseReply"} <= set(models)
    assert set(models["MapMsg"]["required"]) >= {"origin_x", "resolution", "width", "data"}
    assert "name" in models["GoalCmd"]["properties"]
