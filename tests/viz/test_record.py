"""pioneer-record (MCAP) against a real daemon on the emulator (a fresh robot at the origin),
read back with the mcap reader; pioneer-bridge plot from the recording, with and without
matplotlib."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from bridge.fox import PLANNED_ONLY, TOPICS
from sim_firmware.launch import PY

from .conftest import Robot
from .test_viz import _ready


@pytest.fixture(scope="module")
def recording(robot: Robot, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    robot.idle()
    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    p = subprocess.Popen(
        [PY, "-m", "bridge.record", str(path), "--until-idle", *robot.client_args()],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _ready(p, "recording pioneer/t1/")
    robot.w.pump()
    reply = robot.w.goal(1.0, 0.0)  # along the free corridor of the office world
    assert reply.accepted
    out, err = p.communicate(timeout=60)
    assert p.returncode == 0, out + err
    robot.idle()
    return path, out


def test_record_writes_every_channel_with_its_schema(recording: tuple[Path, str]) -> None:
    path, out = recording
    with path.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        channels = {ch.topic: ch for ch in summary.channels.values()}
        counts = {
            summary.channels[cid].topic: n
            for cid, n in summary.statistics.channel_message_counts.items()
        }
        for topic, (schema_name, encoding) in TOPICS.items():
            if topic in PLANNED_ONLY:
                assert topic not in channels  # planned mode only; this daemon runs paper
                continue
            ch = channels[topic]
            assert ch.message_encoding == encoding, topic
            assert summary.schemas[ch.schema_id].name == schema_name, topic
        raw_schema = json.loads(summary.schemas[channels["/raw/odom"].schema_id].data)
        assert set(raw_schema["properties"]) == {"t", "x", "y", "theta", "v", "w"}
        # one converted message per raw sample
        assert counts["/tf"] == counts["/raw/odom"]
        assert counts["/sonar/cones"] == counts["/sonar/echoes"] == counts["/raw/sonar"]
        assert counts["/nav/controllers"] == counts["/raw/nav"]
        assert counts["/raw/status"] > 0 and counts["/nav/goal"] > 0
        # the recorder's own count of what it received
        for key in ("odom", "sonar", "status", "nav"):
            assert f"{key} {counts['/raw/' + key]}" in out
        # a goal 1 m away at <= 0.3 m/s: > 3 simulated s at 10 Hz
        assert counts["/raw/odom"] >= 30
        # raw JSON read back: the goal ran and ended in the recording
        nav = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/raw/nav"])]
        assert any(
            n["last_result"] and n["last_result"]["outcome"].startswith("reached") for n in nav
        )


def test_plot_redraws_table_and_figures_from_a_recording(
    recording: tuple[Path, str], tmp_path: Path
) -> None:
    path, _ = recording
    r = subprocess.run(
        [PY, "-m", "bridge", "plot", str(path), "--out", str(tmp_path), "--world", "office"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Traveled Distance" in r.stdout and "the daemon's odometry" in r.stdout
    for name in ("table_i.txt", "fig8_energy.png", "fig9_states.png", "fig10_path.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert "outcome: reached" in (tmp_path / "table_i.txt").read_text()


def test_plot_without_matplotlib_writes_the_table_and_says_how(
    recording: tuple[Path, str], tmp_path: Path
) -> None:
    """The onboard install has no matplotlib: an import blocker stands in for its absence."""
    path, _ = recording
    code = (
        "import sys; sys.modules['matplotlib'] = None\n"
        "from bridge.cli import main\n"
        f"sys.exit(main(['plot', {str(path)!r}, '--out', {str(tmp_path)!r}]))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Traveled Distance" in r.stdout
    assert "pip install 'pioneer-bridge[plot]'" in r.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table_i.txt"]


def test_readme_python_snippet_drives_the_robot(robot: Robot) -> None:
    """The README's "same from Python" block, run as written against the daemon (only the
    robot name and the endpoint changed)."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    sec = text[text.index("The same from Python") :]
    code = sec[sec.index("```python") + 9 : sec.index("```", sec.index("```python") + 9)]
    code = code.replace("pioneer/pioneer1", "pioneer/t1").replace(
        "tcp/127.0.0.1:7447", robot.endpoint
    )
    robot.idle()
    w = robot.w
    r = subprocess.run([PY, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert '"accepted":true' in r.stdout
    w.pump()
    assert max(o.v for o in w.history["odom"][-80:]) > 0.1  # it drove
    w.wait_for(lambda w: not w.status.estop and w.nav.state == "idle", 5, "cleared and idle")
    robot.idle()


def test_converter_skips_samples_not_in_the_daemon_schema(tmp_path: Path) -> None:
    """In process: a bad sample is counted and skipped, the next good one is written."""
    from bridge.messages import Odom
    from bridge.record import McapRecorder

    rec = McapRecorder(tmp_path / "x.mcap")
    rec.feed("odom", b'{"t": "not a number"}', 1_000)
    rec.feed("odom", Odom(t=1, x=1, y=2, theta=0.5, v=0, w=0).model_dump_json().encode(), 2_000)
    rec.close()
    assert rec.out.bad == 1 and rec.out.counts["odom"] == 1
    with (tmp_path / "x.mcap").open("rb") as fh:
        msgs = [(c.topic, m.log_time) for _, c, m in make_reader(fh).iter_messages()]
    assert sorted(msgs) == [("/raw/odom", 2_000), ("/tf", 2_000)]


def test_map_and_path_become_a_foxglove_grid_and_a_line_strip(tmp_path: Path) -> None:
    """In process: a planned-mode map and path (the daemon's JSON) are written as the raw JSON
    and as foxglove.Grid / foxglove.SceneUpdate (decoded here from the schema in the file), cell
    bytes and path points intact; an empty path deletes the drawn one."""
    import base64
    import zlib

    import numpy as np
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    from bridge.messages import MapMsg, PathMsg
    from bridge.record import McapRecorder

    cells = np.full((3, 4), 255, dtype=np.uint8)
    cells[1, 2] = 100
    m = MapMsg(
        t=1.0, frame="map", origin_x=-1.0, origin_y=2.0, resolution=0.05, width=4, height=3,
        data=base64.b64encode(zlib.compress(cells.tobytes())).decode(), source="map+sonar",
    )  # fmt: skip
    p = PathMsg(t=1.0, frame="map", goal=[1.0, 1.0], points=[[0.0, 0.0], [1.0, 1.0]],
                waypoint=[0.5, 0.5])  # fmt: skip
    rec = McapRecorder(tmp_path / "m.mcap")
    rec.feed("map", m.model_dump_json().encode(), 1_000)
    rec.feed("path", p.model_dump_json().encode(), 2_000)
    rec.feed("path", PathMsg(t=2.0, frame="map").model_dump_json().encode(), 3_000)
    rec.close()
    got, classes = {}, {}
    with (tmp_path / "m.mcap").open("rb") as fh:
        for schema, c, msg in make_reader(fh).iter_messages():
            got[(c.topic, msg.log_time)] = msg.data
            if c.message_encoding == "protobuf":
                pool = descriptor_pool.DescriptorPool()
                for f in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
                    pool.Add(f)
                desc = pool.FindMessageTypeByName(schema.name)
                classes[c.topic] = message_factory.GetMessageClass(desc)
    assert set(got) == {
        ("/raw/map", 1_000), ("/nav/map", 1_000),
        ("/raw/path", 2_000), ("/nav/path", 2_000), ("/raw/path", 3_000), ("/nav/path", 3_000),
    }  # fmt: skip
    grid = classes["/nav/map"].FromString(got[("/nav/map", 1_000)])
    assert (grid.column_count, grid.row_stride, grid.frame_id) == (4, 4, "map")
    assert grid.pose.position.x == -1.0 and grid.cell_size.x == 0.05
    assert grid.data == cells.tobytes()
    drawn = classes["/nav/path"].FromString(got[("/nav/path", 2_000)])
    pts = [(q.x, q.y) for q in drawn.entities[0].lines[0].points]
    assert pts == [(0.0, 0.0), (1.0, 1.0)] and drawn.entities[0].frame_id == "map"
    assert classes["/nav/path"].FromString(got[("/nav/path", 3_000)]).deletions[0].id == "path"


def test_on_a_map_the_estimate_is_drawn_in_map_with_a_map_to_odom_transform(
    tmp_path: Path,
) -> None:
    """In process: with MCL (nav.localizer = mcl) the pose estimate is in ``map`` and /tf
    gains map -> odom such that map -> odom -> base_link lands on the estimate; without a
    map the estimate stays in ``odom`` and no map -> odom is sent."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    from bridge.messages import Nav, Odom
    from bridge.record import McapRecorder

    rec = McapRecorder(tmp_path / "t.mcap")
    rec.feed("odom", Odom(t=1, x=1.0, y=0.5, theta=0.3, v=0, w=0).model_dump_json().encode(), 1)
    nav = Nav(t=1, state="idle", pose=[2.0, 1.0, math.pi / 2], localizer="mcl")
    rec.feed("nav", nav.model_dump_json().encode(), 2)
    plain = Nav(t=2, state="idle", pose=[1.0, 0.5, 0.3], localizer="odometry")
    rec.feed("nav", plain.model_dump_json().encode(), 3)
    rec.close()
    got: dict[tuple[str, int], Any] = {}
    with (tmp_path / "t.mcap").open("rb") as fh:
        for schema, c, msg in make_reader(fh).iter_messages():
            if c.message_encoding != "protobuf":
                continue
            pool = descriptor_pool.DescriptorPool()
            for f in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
                pool.Add(f)
            cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
            got[(c.topic, msg.log_time)] = cls.FromString(msg.data)
    assert got[("/nav/pose", 2)].frame_id == "map" and got[("/nav/pose", 3)].frame_id == "odom"
    assert ("/tf", 3) not in got
    (tf,) = got[("/tf", 2)].transforms
    assert (tf.parent_frame_id, tf.child_frame_id) == ("map", "odom")
    a = 2.0 * math.atan2(tf.rotation.z, tf.rotation.w)
    x = tf.translation.x + math.cos(a) * 1.0 - math.sin(a) * 0.5  # odom (1, 0.5) into map
    y = tf.translation.y + math.sin(a) * 1.0 + math.cos(a) * 0.5
    assert math.isclose(x, 2.0, abs_tol=1e-9) and math.isclose(y, 1.0, abs_tol=1e-9)
    assert math.isclose(math.remainder(a + 0.3 - math.pi / 2, math.tau), 0.0, abs_tol=1e-9)
