"""JSON message models of the Zenoh API (SI units). Bump SCHEMA_VERSION on incompatible change.

Key space under ``<p> = pioneer/<robot name>``: see KEYS below; `pioneer-bridge schema` prints the
JSON Schema of every model.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any, Literal, get_type_hints

from pydantic import BaseModel, ConfigDict, Field, create_model, field_validator, model_validator

from control.diag import ControllerDiag, HeadingFixState

# 1.1: link "refused", mode/nav "paused", "odometry_reset"
# 1.2: honest goal outcomes: "reached_uncertain"; GoalResult sigma/error_bound/radius; Nav
#      pose_cov/pose_sigma (the estimate's uncertainty); GoalReply/GoalMsg state the acceptance
#      rule (tolerance, radius, radius_growth, k_sigma)
# 1.3: a given map (nav.map): <p>/map (occupancy grid), <p>/path (planned path),
#      cmd/initial_pose + initial_pose query; goals by a map goal's name (GoalCmd.name);
#      GoalReply x/y/name; Nav localizer
# 1.4: Info odometry (the odometry calibration in force and learned)
SCHEMA_VERSION = "1.4"

LinkState = Literal["disconnected", "connecting", "connected", "refused"]
Mode = Literal["idle", "navigating", "paused", "teleop", "stopped", "estop"]
GoalOutcome = Literal[
    "reached",  # the estimate is within the radius and its uncertainty supports it
    "reached_uncertain",  # the estimate arrived, but distance + k_sigma x sigma > radius
    "unreachable",
    "cancelled",
    "preempted",
    "estop",
    "link_lost",
    "blocked",
    "odometry_reset",
]


class _Msg(BaseModel):
    model_config = ConfigDict(extra="forbid")


def _finite(v: float) -> float:
    if not math.isfinite(v):
        raise ValueError("must be a finite number")
    return v


# --- telemetry ---------------------------------------------------------------------------


class Odom(_Msg):
    """Odometry pose (m, rad) and velocity (m/s, rad/s) from the newest SIP; t in daemon seconds."""

    t: float
    x: float
    y: float
    theta: float
    v: float
    w: float


class SonarPoseMsg(_Msg):
    x: float
    y: float
    heading: float


class Sonar(_Msg):
    """Full 16-sonar ring; ranges in m (max_range = no echo), stamps = when each was last read."""

    t: float
    ranges: list[float]
    stamps: list[float]
    max_range: float
    poses: list[SonarPoseMsg]


class Laser(_Msg):
    """One laser scan (simulated LMS200, only when the robot has one). Reading i looks along
    angle_min + i * angle_increment (rad, laser frame, counter-clockwise); ranges in m,
    max_range = no echo; pose = the laser on the robot (x forward, y left, heading)."""

    t: float
    angle_min: float
    angle_increment: float
    ranges: list[float]
    max_range: float
    pose: SonarPoseMsg


class LoopStats(_Msg):
    target_hz: float
    rate_hz: float
    cycles: int
    overruns: int
    late_sips: int
    sip_age_ms: float = 0.0  # mean age of the newest SIP when a cycle runs (simulated ms)


class ErrorCounters(_Msg):
    bad_checksum: int = 0
    bad_length: int = 0
    junk_bytes: int = 0
    link_losses: int = 0
    handshake_failures: int = 0
    bad_commands: int = 0


class RobotIdentity(_Msg):
    name: str
    robot_class: str
    subclass: str


class Status(_Msg):
    t: float
    link: LinkState
    link_detail: str = ""
    robot: RobotIdentity | None = None
    motors_enabled: bool = False
    sonar_enabled: bool = False
    battery_v: float | None = None
    stall_left: bool = False
    stall_right: bool = False
    bumpers_front: int = 0
    bumpers_rear: int = 0
    robot_estop: bool = False  # the robot's own e-stop button (flags bit 5)
    estop: bool = False  # the daemon's latched e-stop
    state_error: str | None = None  # e-stop state file missing/corrupt/unwritable (estop held)
    mode: Mode
    mode_detail: str = ""  # why the mode was entered (e.g. "rear bumper pressed")
    loop: LoopStats
    errors: ErrorCounters
    baud: int | None = None


def _diag_fields(cls: type) -> dict[str, Any]:
    """The fields of a control.diag dataclass (the one definition), as pydantic field
    definitions (type, required), in their order."""
    hints = get_type_hints(cls)
    return {f.name: (hints[f.name], ...) for f in dataclasses.fields(cls)}


if TYPE_CHECKING:  # mypy's view: the dataclass's attributes (plus the name)

    class ControllerMsg(_Msg, ControllerDiag):
        name: str

    class LocalizationMsg(_Msg, HeadingFixState):
        pass

else:
    # one controller's diagnostics on <p>/nav: its name and every field of ControllerDiag
    ControllerMsg = create_model(
        "ControllerMsg",
        __base__=_Msg,
        __module__=__name__,
        name=(str, ...),
        **_diag_fields(ControllerDiag),
    )
    # the heading corrections' footing on <p>/nav: every field of HeadingFixState
    LocalizationMsg = create_model(
        "LocalizationMsg", __base__=_Msg, __module__=__name__, **_diag_fields(HeadingFixState)
    )


class GoalMsg(_Msg):
    id: str
    x: float
    y: float
    tolerance: float  # as requested (or the default)
    radius: float  # acceptance radius in force now (the tolerance unless radius_growth > 0)
    travelled: float  # m of odometry path since the goal started
    radius_growth: float = 0.0  # opt-in (nav.odometry_error): radius = max(tol, this x path)
    k_sigma: float = 3.0  # "reached" needs distance + k_sigma x pose_sigma <= radius


class GoalResult(_Msg):
    """How a goal ended. For "reached"/"reached_uncertain": ``distance`` from the pose estimate
    to the goal, ``sigma`` the estimate's position sd (m, worst direction), ``error_bound`` =
    distance + k_sigma x sigma (how far off the robot may truly be), ``radius`` in force."""

    id: str
    outcome: GoalOutcome
    t: float
    distance: float | None = None
    detail: str = ""
    sigma: float | None = None
    error_bound: float | None = None
    radius: float | None = None


class Nav(_Msg):
    t: float
    state: Literal["idle", "navigating", "paused"]
    goal: GoalMsg | None = None
    distance: float | None = None
    # the navigator's pose estimate while a goal is active (odom stays raw odometry):
    pose: list[float] | None = None  # [x, y, theta] it steers by (corrected odometry)
    pose_cov: list[list[float]] | None = None  # 3x3 covariance of (x, y, theta), m^2 / rad^2
    pose_sigma: float | None = None  # m, position sd in the worst direction (error ellipse)
    u: float = 0.0  # fused command before limits
    w: float = 0.0
    controllers: list[ControllerMsg] = Field(default_factory=list)
    system_energy: float | None = None
    phase_change: bool = False
    elapsed: float | None = None
    last_result: GoalResult | None = None
    # planned mode: "mcl" (localised on the given map; pose/pose_cov also between goals) or
    # "odometry" (the fused navigator's corrected odometry); None in paper mode
    localizer: Literal["odometry", "mcl"] | None = None
    # while a goal runs: the heading corrections' footing (references learned, the share of
    # wall fits along them, fixes paused among an obstacle field's faces, guard refusals)
    localization: LocalizationMsg | None = None
    # planned mode, while a goal has a path: metres left along it (the pose to the path's
    # nearest point, then the path to the goal); None otherwise (the bar falls back to distance)
    path_remaining: float | None = None


MAP_ENCODING: Literal["zlib+base64:uint8"] = "zlib+base64:uint8"


class MapMsg(_Msg):
    """The planned navigator's occupancy grid (the given map's walls merged with the sonar
    grid), in the nav frame: cell (row i, column j) covers x in [origin_x + j resolution,
    + resolution), y likewise from origin_y; rows run along +y. ``data`` = base64 of the zlib
    stream of width x height uint8, row-major from row 0: 0..100 = occupancy probability in
    percent, 255 = unknown (never observed). Published at most once a (simulated) second, and
    only on change."""

    t: float
    frame: Literal["map", "odom"]  # map: the given map's frame; odom: corrected odometry
    origin_x: float
    origin_y: float
    resolution: float  # m per cell
    width: int  # cells along x
    height: int  # cells along y
    encoding: Literal["zlib+base64:uint8"] = MAP_ENCODING
    data: str
    source: Literal["sonar", "map+sonar"]  # sonar grid only, or with the given map's walls


class PathMsg(_Msg):
    """The planned path (nav frame, m) from near the robot to the goal, on change; ``points``
    empty when there is none (no goal, or no path found yet: the robot seeks the goal)."""

    t: float
    frame: Literal["map", "odom"]
    goal_id: str | None = None
    goal: list[float] | None = None  # [x, y]
    points: list[list[float]] = Field(default_factory=list)  # [[x, y], ...]
    waypoint: list[float] | None = None  # [x, y] the point the controllers seek now


# --- commands ------------------------------------------------------------------------------


def _finite_opt(v: float | None) -> float | None:
    return None if v is None else _finite(v)


class GoalCmd(_Msg):
    """A goal in the nav frame (x, y in m; the map's frame with nav.map), or by the name of a
    goal of the given map (``name``, e.g. a MobileRobots Cairn Goal)."""

    x: float | None = None
    y: float | None = None
    name: str | None = Field(default=None, min_length=1, max_length=200)
    tolerance: float | None = Field(default=None, gt=0.0, le=5.0)

    _fin = field_validator("x", "y")(_finite_opt)

    @model_validator(mode="after")
    def _where(self) -> GoalCmd:
        xy = (self.x is not None, self.y is not None)
        if self.name is not None and any(xy):
            raise ValueError("give either x and y, or name (a goal of the map), not both")
        if self.name is None and not all(xy):
            raise ValueError("give x and y (m), or name (a goal of the map)")
        return self


class GoalReply(_Msg):
    """Accepted goals state the acceptance rule in force (see GoalMsg)."""

    accepted: bool
    id: str | None = None
    reason: str | None = None
    tolerance: float | None = None
    radius: float | None = None
    radius_growth: float | None = None
    k_sigma: float | None = None
    x: float | None = None  # accepted: the goal in the nav frame (m), also for a named goal
    y: float | None = None
    name: str | None = None  # the map goal's name, when given by name


class InitialPoseCmd(_Msg):
    """Re-initialise localisation on the given map (nav.map): particles around (x, y, theta)
    (m, m, rad, map frame) with the standard deviations given (default: the MCL's)."""

    x: float
    y: float
    theta: float
    sigma_x: float | None = Field(default=None, gt=0.0, le=10.0)
    sigma_y: float | None = Field(default=None, gt=0.0, le=10.0)
    sigma_theta: float | None = Field(default=None, gt=0.0, le=math.pi)

    _fin = field_validator("x", "y", "theta")(_finite)


class InitialPoseReply(_Msg):
    accepted: bool
    reason: str | None = None
    pose: list[float] | None = None  # [x, y, theta] applied
    sigma: list[float] | None = None  # [sigma_x, sigma_y, sigma_theta] applied


class VelCmd(_Msg):
    v: float
    w: float

    _fin = field_validator("v", "w")(_finite)


class StopCmd(_Msg):
    """Empty payload is fine; stops the robot and ends any goal."""


class EstopCmd(_Msg):
    action: Literal["engage", "clear"]


class Versions(_Msg):
    bridge: str
    schema_version: str
    zenoh: str
    python: str


class OdometryCalibrationMsg(_Msg):
    """A robot's systematic odometry errors, each with its sd (docs/localization.md,
    "Learned odometry")."""

    rotation_factor: float  # odometric / true rotation (the wheelbase error)
    drift_rate: float  # rad of heading drift per m of straight travel
    distance_factor: float  # odometric / true distance (the wheel scale)
    rot_sigma: float
    drift_sigma: float  # rad/m
    scale_sigma: float


class OdometryInfo(_Msg):
    """The navigator's odometry calibration: what it started with and what it has learned."""

    # where the calibration the navigator started with came from: none set, the [nav] config
    # (rotation_factor, drift_rate, distance_factor), or the learned-odometry file
    source: Literal["none", "config", "learned"]
    file: str | None  # the learned-odometry file (None: nav.learn_odometry off)
    rotation_factor: float | None  # in force since the start (None: not calibrated)
    drift_rate: float | None
    distance_factor: float | None
    # what the pose estimate has learned so far (written to `file` after every goal); None
    # before the robot connects and in paper mode
    learned: OdometryCalibrationMsg | None = None


class Info(_Msg):
    name: str
    key_prefix: str
    robot: RobotIdentity | None
    robot_params: str | None
    versions: Versions
    schema_version: str = SCHEMA_VERSION
    config: dict[str, object]
    keys: dict[str, str]
    odometry: OdometryInfo | None = None


# key suffix -> (model, role); role: pub (published every cycle), put (subscriber), query
KEYS: dict[str, tuple[type[BaseModel], str]] = {
    "odom": (Odom, "pub"),
    "sonar": (Sonar, "pub"),
    "laser": (Laser, "pub (when the robot has a laser, one per scan)"),
    "status": (Status, "pub"),
    "nav": (Nav, "pub"),
    "map": (MapMsg, "pub (planned mode: at most once a second, on change)"),
    "path": (PathMsg, "pub (planned mode: on change)"),
    "cmd/goal": (GoalCmd, "put"),
    "goal": (GoalCmd, "query -> GoalReply"),
    "cmd/initial_pose": (InitialPoseCmd, "put (needs nav.map)"),
    "initial_pose": (InitialPoseCmd, "query -> InitialPoseReply (needs nav.map)"),
    "cmd/vel": (VelCmd, "put"),
    "cmd/stop": (StopCmd, "put"),
    "cmd/estop": (EstopCmd, "put"),
    "info": (Info, "query"),
}


def all_schemas() -> dict[str, object]:
    models: list[type[BaseModel]] = [
        Odom,
        Sonar,
        Laser,
        Status,
        Nav,
        MapMsg,
        PathMsg,
        GoalCmd,
        GoalReply,
        InitialPoseCmd,
        InitialPoseReply,
        VelCmd,
        StopCmd,
        EstopCmd,
        Info,
    ]
    return {
        "schema_version": SCHEMA_VERSION,
        "keys": {k: {"model": m.__name__, "role": r} for k, (m, r) in KEYS.items()},
        "models": {m.__name__: m.model_json_schema() for m in models},
    }
