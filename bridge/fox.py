"""Daemon telemetry (the JSON of ``<p>/odom|sonar|status|nav``) as Foxglove messages.

One converter for the live view (`pioneer-viz`, a Foxglove WebSocket server) and the recorder
(`pioneer-record`, an MCAP file): both log into a ``foxglove.Context``, only the sink differs.
Needs the ``[viz]`` extra (foxglove-sdk); the daemon never imports this module.

Topics (well-known Foxglove schemas, https://docs.foxglove.dev/docs/sdk/schemas):

| topic | schema | from |
|---|---|---|
| ``/tf`` | ``foxglove.FrameTransforms`` odom -> base_link; map -> odom (MCL on a map) | odom, nav |
| ``/sonar/cones`` | ``foxglove.SceneUpdate``: a flat 15 deg wedge per sonar, to its range | sonar |
| ``/sonar/echoes`` | ``foxglove.PointCloud`` (x, y, z, range; float32) in base_link | sonar |
| ``/nav/goal`` | ``foxglove.SceneUpdate``: the goal disc (radius in force), nav frame | nav |
| ``/nav/pose`` | ``foxglove.PoseInFrame``: the navigator's pose estimate, nav frame | nav |
| ``/nav/controllers`` | JSON: u, w, system energy, per controller active (1/0) and energy | nav |
| ``/nav/map`` | ``foxglove.Grid``: uint8 ``occupancy`` (0-100 %, 255 unknown) | map (planned) |
| ``/nav/path`` | ``foxglove.SceneUpdate``: the path (line strip), the waypoint | path (planned) |
| ``/raw/<key>`` | JSON, schema = the daemon's own JSON Schema of that message | every key |

Message timestamps and log times are the wall clock at reception (ns); the daemon's own ``t``
stays in the raw JSON. The map and the path are in the message's own frame (``map`` with a given
map, else ``odom``); so are the goal and the pose estimate (``map`` when ``nav.localizer`` is
``mcl``). With MCL, ``/tf`` also carries map -> odom, the estimate composed with the inverse of
the latest raw odometry (as ROS's AMCL publishes it), so the raw odometry, the sonar and the map
line up in one 3D panel.
"""

from __future__ import annotations

import json
import math
import struct
from typing import Any

import foxglove
from foxglove.channels import (
    FrameTransformsChannel,
    GridChannel,
    PointCloudChannel,
    PoseInFrameChannel,
    SceneUpdateChannel,
)
from foxglove.messages import (
    Color,
    CylinderPrimitive,
    FrameTransform,
    FrameTransforms,
    Grid,
    LinePrimitive,
    LinePrimitiveLineType,
    PackedElementField,
    PackedElementFieldNumericType,
    Point3,
    PointCloud,
    Pose,
    PoseInFrame,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneUpdate,
    Timestamp,
    TriangleListPrimitive,
    Vector2,
    Vector3,
)
from pydantic import BaseModel

from .messages import MapMsg, Nav, Odom, PathMsg, Sonar, Status

# map, path: planned mode only (`pioneer-bridge plot` draws them in Fig. 10 too)
KEYS = ("odom", "sonar", "status", "nav", "map", "path")
MODELS: dict[str, type[BaseModel]] = {
    "odom": Odom,
    "sonar": Sonar,
    "status": Status,
    "nav": Nav,
    "map": MapMsg,
    "path": PathMsg,
}
MAP, ODOM, BASE = "map", "odom", "base_link"
CONE_HALF_ANGLE = math.radians(7.5)  # drawn beam half-width (the emulator's cone model: 15 deg)
CONE_ARC = 4  # triangles per wedge

CONTROLLERS_SCHEMA: dict[str, Any] = {
    "title": "pioneer.nav_controllers",
    "type": "object",
    "properties": {
        "t": {"type": "number", "description": "daemon time (s)"},
        "u": {"type": "number", "description": "fused linear command (m/s)"},
        "w": {"type": "number", "description": "fused angular command (rad/s)"},
        "system_energy": {"type": "number", "description": "V of eq. 9"},
        "phase_change": {"type": "integer", "description": "1 on a phase change"},
        "controllers": {
            "type": "object",
            "additionalProperties": {
                "type": "object",
                "properties": {
                    "active": {"type": "integer", "description": "1 = active, 0 = inactive"},
                    "in_context": {"type": "integer"},
                    "energy": {"type": "number"},
                    "u": {"type": "number"},
                    "w": {"type": "number"},
                    "covariance_u": {"type": "number"},
                    "covariance_w": {"type": "number"},
                },
            },
        },
    },
}

# topic -> (schema name, message encoding): what a recording or a live client sees
TOPICS: dict[str, tuple[str, str]] = {
    "/tf": ("foxglove.FrameTransforms", "protobuf"),
    "/sonar/cones": ("foxglove.SceneUpdate", "protobuf"),
    "/sonar/echoes": ("foxglove.PointCloud", "protobuf"),
    "/nav/goal": ("foxglove.SceneUpdate", "protobuf"),
    "/nav/pose": ("foxglove.PoseInFrame", "protobuf"),
    "/nav/controllers": ("pioneer.nav_controllers", "json"),
    "/nav/map": ("foxglove.Grid", "protobuf"),
    "/nav/path": ("foxglove.SceneUpdate", "protobuf"),
    **{f"/raw/{k}": (f"pioneer.{k}", "json") for k in KEYS},
}
PLANNED_ONLY = frozenset({"/nav/map", "/nav/path", "/raw/map", "/raw/path"})


def _stamp(ns: int) -> Timestamp:
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _yaw(theta: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2))


def _pose(x: float, y: float, theta: float = 0.0, z: float = 0.0) -> Pose:
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=_yaw(theta))


def echo_points(s: Sonar) -> list[tuple[float, float, float]]:
    """(x, y, range) in base_link of every reading that returned an echo (range < max)."""
    out = []
    for r, p in zip(s.ranges, s.poses, strict=False):
        if r < s.max_range:
            out.append((p.x + r * math.cos(p.heading), p.y + r * math.sin(p.heading), r))
    return out


def controllers_json(n: Nav) -> dict[str, Any]:
    return {
        "t": n.t,
        "u": n.u,
        "w": n.w,
        "system_energy": n.system_energy if n.system_energy is not None else 0.0,
        "phase_change": int(n.phase_change),
        "controllers": {
            c.name: {
                "active": int(c.active),
                "in_context": int(c.in_context),
                "energy": c.energy,
                "u": c.u,
                "w": c.w,
                "covariance_u": min(c.covariance_u, 1e9),
                "covariance_w": min(c.covariance_w, 1e9),
            }
            for c in n.controllers
        },
    }


class FoxgloveOut:
    """Channels in one ``foxglove.Context``; ``feed`` one raw sample of a daemon key."""

    def __init__(self, context: foxglove.Context) -> None:
        c = context
        self.tf = FrameTransformsChannel("/tf", context=c)
        self.cones = SceneUpdateChannel("/sonar/cones", context=c)
        self.echoes = PointCloudChannel("/sonar/echoes", context=c)
        self.goal = SceneUpdateChannel("/nav/goal", context=c)
        self.pose = PoseInFrameChannel("/nav/pose", context=c)
        self.ctrl = foxglove.Channel("/nav/controllers", schema=CONTROLLERS_SCHEMA, context=c)
        self.map = GridChannel("/nav/map", context=c)
        self.path = SceneUpdateChannel("/nav/path", context=c)
        self.raw = {
            k: foxglove.Channel(
                f"/raw/{k}",
                schema=foxglove.Schema(
                    name=f"pioneer.{k}",
                    encoding="jsonschema",
                    data=json.dumps(MODELS[k].model_json_schema()).encode(),
                ),
                message_encoding="json",
                context=c,
            )
            for k in KEYS
        }
        self._had_goal = False
        self._last_odom: tuple[float, float, float] | None = None  # raw, for map -> odom
        self.counts: dict[str, int] = dict.fromkeys(KEYS, 0)
        self.bad = 0

    def feed(self, key: str, raw: bytes, ns: int) -> None:
        """Log ``raw`` (the daemon's JSON for ``key``) and what it converts to, at time ``ns``."""
        if key not in self.raw:
            return
        try:
            msg = MODELS[key].model_validate_json(raw)
        except ValueError:  # not the daemon's schema (another version?): counted, skipped
            self.bad += 1
            return
        self.raw[key].log(raw, log_time=ns)
        self.counts[key] += 1
        if isinstance(msg, Odom):
            self._odom(msg, ns)
        elif isinstance(msg, Sonar):
            self._sonar(msg, ns)
        elif isinstance(msg, Nav):
            self._nav(msg, ns)
        elif isinstance(msg, MapMsg):
            self._map(msg, ns)
        elif isinstance(msg, PathMsg):
            self._path(msg, ns)

    def _map(self, m: MapMsg, ns: int) -> None:
        from .maptelemetry import decode_grid  # numpy: the viz extra has it

        cells = decode_grid(m)
        field = PackedElementField(
            name="occupancy", offset=0, type=PackedElementFieldNumericType.Uint8
        )
        grid = Grid(
            timestamp=_stamp(ns),
            frame_id=m.frame,
            pose=_pose(m.origin_x, m.origin_y),
            column_count=m.width,
            cell_size=Vector2(x=m.resolution, y=m.resolution),
            row_stride=m.width,
            cell_stride=1,
            fields=[field],
            data=cells.tobytes(),
        )
        self.map.log(grid, log_time=ns)

    def _path(self, p: PathMsg, ns: int) -> None:
        ts = _stamp(ns)
        if not p.points:
            self.path.log(
                SceneUpdate(deletions=[SceneEntityDeletion(timestamp=ts, id="path")]), log_time=ns
            )
            return
        line = LinePrimitive(
            type=LinePrimitiveLineType.LineStrip,
            pose=_pose(0.0, 0.0, z=0.01),
            thickness=0.04,
            scale_invariant=False,
            points=[Point3(x=x, y=y, z=0.0) for x, y in p.points],
            color=Color(r=0.1, g=0.4, b=0.9, a=0.9),
        )
        discs = []
        if p.waypoint is not None:
            wx, wy = p.waypoint
            discs.append(
                CylinderPrimitive(
                    pose=_pose(wx, wy, z=0.01),
                    size=Vector3(x=0.1, y=0.1, z=0.02),
                    bottom_scale=1.0,
                    top_scale=1.0,
                    color=Color(r=0.1, g=0.4, b=0.9, a=0.9),
                )
            )
        ent = SceneEntity(timestamp=ts, frame_id=p.frame, id="path", lines=[line], cylinders=discs)
        self.path.log(SceneUpdate(entities=[ent]), log_time=ns)

    def _odom(self, o: Odom, ns: int) -> None:
        self._last_odom = (o.x, o.y, o.theta)
        tf = FrameTransform(
            timestamp=_stamp(ns),
            parent_frame_id=ODOM,
            child_frame_id=BASE,
            translation=Vector3(x=o.x, y=o.y, z=0.0),
            rotation=_yaw(o.theta),
        )
        self.tf.log(FrameTransforms(transforms=[tf]), log_time=ns)

    def _sonar(self, s: Sonar, ns: int) -> None:
        ts = _stamp(ns)
        tris: list[Point3] = []
        colors: list[Color] = []
        for r, p in zip(s.ranges, s.poses, strict=False):
            echo = r < s.max_range
            col = Color(r=1.0, g=0.55, b=0.0, a=0.35) if echo else Color(r=0.5, g=0.5, b=0.5, a=0.1)
            for k in range(CONE_ARC):
                a0 = p.heading - CONE_HALF_ANGLE + 2 * CONE_HALF_ANGLE * k / CONE_ARC
                a1 = p.heading - CONE_HALF_ANGLE + 2 * CONE_HALF_ANGLE * (k + 1) / CONE_ARC
                tris += [
                    Point3(x=p.x, y=p.y, z=0.0),
                    Point3(x=p.x + r * math.cos(a0), y=p.y + r * math.sin(a0), z=0.0),
                    Point3(x=p.x + r * math.cos(a1), y=p.y + r * math.sin(a1), z=0.0),
                ]
                colors += [col, col, col]
        ent = SceneEntity(
            timestamp=ts,
            frame_id=BASE,
            id="sonar",
            frame_locked=True,
            triangles=[TriangleListPrimitive(points=tris, colors=colors)],
        )
        self.cones.log(SceneUpdate(entities=[ent]), log_time=ns)
        pts = echo_points(s)
        data = b"".join(struct.pack("<ffff", x, y, 0.0, r) for x, y, r in pts)
        f32 = PackedElementFieldNumericType.Float32
        fields = [
            PackedElementField(name=n, offset=4 * i, type=f32)
            for i, n in enumerate(("x", "y", "z", "range"))
        ]
        cloud = PointCloud(
            timestamp=ts,
            frame_id=BASE,
            pose=_pose(0.0, 0.0),
            point_stride=16,
            fields=fields,
            data=data,
        )
        self.echoes.log(cloud, log_time=ns)

    def _map_to_odom(self, est: tuple[float, float, float], ns: int) -> None:
        """map -> odom = (map -> base_link estimate) * (odom -> base_link raw)^-1."""
        if self._last_odom is None:
            return
        ox, oy, oth = self._last_odom
        x, y, th = est
        a = th - oth
        c, s = math.cos(a), math.sin(a)
        tf = FrameTransform(
            timestamp=_stamp(ns),
            parent_frame_id=MAP,
            child_frame_id=ODOM,
            translation=Vector3(x=x - (c * ox - s * oy), y=y - (s * ox + c * oy), z=0.0),
            rotation=_yaw(a),
        )
        self.tf.log(FrameTransforms(transforms=[tf]), log_time=ns)

    def _nav(self, n: Nav, ns: int) -> None:
        ts = _stamp(ns)
        frame = MAP if n.localizer == "mcl" else ODOM
        if n.goal is not None:
            g = n.goal
            disc = CylinderPrimitive(
                pose=_pose(g.x, g.y, z=0.005),
                size=Vector3(x=2 * g.radius, y=2 * g.radius, z=0.01),
                bottom_scale=1.0,
                top_scale=1.0,
                color=Color(r=0.9, g=0.1, b=0.1, a=0.4),
            )
            ent = SceneEntity(timestamp=ts, frame_id=frame, id="goal", cylinders=[disc])
            self.goal.log(SceneUpdate(entities=[ent]), log_time=ns)
            self._had_goal = True
        elif self._had_goal:
            self.goal.log(
                SceneUpdate(deletions=[SceneEntityDeletion(timestamp=ts, id="goal")]), log_time=ns
            )
            self._had_goal = False
        if n.pose is not None:
            x, y, th = n.pose
            self.pose.log(
                PoseInFrame(timestamp=ts, frame_id=frame, pose=_pose(x, y, th)), log_time=ns
            )
            if frame == MAP:
                self._map_to_odom((x, y, th), ns)
        self.ctrl.log(controllers_json(n), log_time=ns)
