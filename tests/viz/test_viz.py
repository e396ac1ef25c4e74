"""pioneer-viz (Foxglove WebSocket) against a real daemon on the emulator, and the committed
layout."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

from bridge.fox import TOPICS
from bridge.messages import Odom
from sim_firmware.launch import PY

from .conftest import Robot
from .foxws import FoxClient

ROOT = Path(__file__).resolve().parents[2]


def _ready(p: subprocess.Popen[str], prefix: str) -> str:
    assert p.stdout is not None
    line = p.stdout.readline()
    assert line.startswith(prefix), line + (p.stderr.read() if p.stderr else "")
    return line


def test_viz_serves_poses_and_sonar_over_foxglove_websocket(robot: Robot) -> None:
    robot.idle()
    v = subprocess.Popen(
        [PY, "-m", "bridge.viz", "--port", "0", *robot.client_args()],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        url = _ready(v, "FOXGLOVE ").split()[1]
        topics = ["/tf", "/sonar/cones", "/sonar/echoes", "/raw/odom", "/nav/goal"]
        with FoxClient(url) as c:
            c.wait_advertised(topics, 20)
            for t in topics:
                assert (c.channels[t]["schemaName"], c.channels[t]["encoding"]) == TOPICS[t]
            assert robot.w.goal(1.2, 0.0).accepted  # move, so the poses are not all zero
            robot.w.wait_for(lambda w: w.odom.x > 0.3, 20, "robot moving")
            c.subscribe(topics)
            got = c.receive(
                {"/tf": 5, "/sonar/cones": 5, "/sonar/echoes": 5, "/raw/odom": 5, "/nav/goal": 1},
                20,
            )
            TF, SU, PC = c.decoder("/tf"), c.decoder("/sonar/cones"), c.decoder("/sonar/echoes")
            tf = TF.FromString(got["/tf"][-1]).transforms[0]
            assert (tf.parent_frame_id, tf.child_frame_id) == ("odom", "base_link")
            xs = [Odom.model_validate_json(r).x for r in got["/raw/odom"]]
            assert tf.translation.x > 0.3 and min(abs(tf.translation.x - x) for x in xs) < 0.05
            assert math.isclose(
                tf.rotation.x**2 + tf.rotation.y**2 + tf.rotation.z**2 + tf.rotation.w**2,
                1.0,
                rel_tol=1e-6,
            )
            cones = SU.FromString(got["/sonar/cones"][-1])
            (ent,) = cones.entities
            assert ent.frame_id == "base_link" and len(ent.triangles[0].points) == 16 * 4 * 3
            cloud = PC.FromString(got["/sonar/echoes"][-1])
            assert cloud.frame_id == "base_link" and cloud.point_stride == 16
            assert 0 < len(cloud.data) // 16 <= 16  # the office walls give echoes
            goal = SU.FromString(got["/nav/goal"][-1])
            disc = goal.entities[0].cylinders[0]
            assert (disc.pose.position.x, disc.pose.position.y) == (1.2, 0.0)
    finally:
        v.terminate()
        assert v.wait(10) == 0
    robot.idle()


def test_committed_layout_is_the_generated_one(tmp_path: Path) -> None:
    from bridge.viz import layout_json

    committed = json.loads((ROOT / "docs" / "foxglove-layout.json").read_text())
    assert committed == json.loads(layout_json())
    text = json.dumps(committed)
    for topic in ("/sonar/cones", "/sonar/echoes", "/nav/goal", "/nav/controllers"):
        assert topic in text and topic in TOPICS
