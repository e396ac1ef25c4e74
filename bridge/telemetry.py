"""Telemetry mappers: daemon state -> the wire messages of bridge/messages.py (pydantic).

Only the publishing side of the cycle uses these; the hot path (decode -> state -> step ->
command, bridge/loop.py) runs before any of them. Navigator diagnostics are read typed
(``control.navigator.StepDiagnostics`` / ``control.diag.ControllerDiag``).
"""

from __future__ import annotations

import dataclasses
import math
import platform
from importlib import metadata
from typing import Any

from control.diag import ControllerDiag, HeadingFixState
from control.outcome import position_sigma
from protocol import RobotParams, RobotState, SyncReply
from protocol.laser import DEFAULT_MOUNT, MAX_RANGE, LaserScan
from protocol.session import LASER_END_DEG, LASER_START_DEG
from protocol.sonar_ring import SonarRing

from .config import BridgeConfig
from .link import RobotLink
from .messages import (
    SCHEMA_VERSION,
    ControllerMsg,
    ErrorCounters,
    GoalMsg,
    GoalResult,
    Info,
    Laser,
    LocalizationMsg,
    LoopStats,
    Nav,
    Odom,
    RobotIdentity,
    Sonar,
    SonarPoseMsg,
    Status,
    Versions,
)
from .modes import ModeMachine, Output

KEYS = (
    "odom",
    "sonar",
    "status",
    "nav",
    "map",
    "path",
    "cmd/goal",
    "goal",
    "cmd/initial_pose",
    "initial_pose",
    "cmd/vel",
    "cmd/stop",
    "cmd/estop",
    "info",
    "alive",
)


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "unknown"


def _fin(x: float) -> float:
    """JSON has no inf/nan: report them as a large sentinel / zero."""
    if math.isnan(x):
        return 0.0
    return x if math.isfinite(x) else 1e300 * (1 if x > 0 else -1)


def identity_msg(ident: SyncReply | None) -> RobotIdentity | None:
    if ident is None:
        return None
    return RobotIdentity(name=ident.name, robot_class=ident.robot_class, subclass=ident.subclass)


def odom_msg(st: RobotState, t: float) -> Odom:
    return Odom(t=t, x=st.x, y=st.y, theta=st.theta, v=st.v, w=st.w)


def sonar_msg(ring: SonarRing, params: RobotParams, t: float) -> Sonar:
    return Sonar(
        t=t,
        ranges=[float(r) for r in ring.ranges],
        stamps=[float(s) if math.isfinite(s) else -1.0 for s in ring.stamps],
        max_range=ring.max_range,
        poses=[SonarPoseMsg(x=p.x, y=p.y, heading=p.heading) for p in params.sonars],
    )


def laser_msg(scan: LaserScan, t: float) -> Laser:
    """One whole scan, as the daemon asked the simulator for it (protocol/session.py)."""
    n = len(scan.ranges)
    span = math.radians(LASER_END_DEG - LASER_START_DEG)
    x, y, heading = DEFAULT_MOUNT
    return Laser(
        t=t,
        angle_min=math.radians(LASER_START_DEG),
        angle_increment=span / (n - 1) if n > 1 else 0.0,
        ranges=list(scan.ranges_m()),
        max_range=MAX_RANGE,
        pose=SonarPoseMsg(x=x, y=y, heading=heading),
    )


def status_msg(
    now: float,
    lk: RobotLink,
    st: RobotState | None,
    machine: ModeMachine,
    loop: LoopStats,
    bad_commands: int,
) -> Status:
    c = lk.counters
    return Status(
        t=now,
        link=lk.state,
        link_detail=lk.detail,
        robot=identity_msg(lk.identity),
        motors_enabled=bool(st and st.motors_enabled),
        sonar_enabled=bool(st and st.sonar_enabled),
        battery_v=st.battery_v if st else None,
        stall_left=bool(st and st.stall_left),
        stall_right=bool(st and st.stall_right),
        bumpers_front=st.bumpers_front if st else 0,
        bumpers_rear=st.bumpers_rear if st else 0,
        robot_estop=bool(st and st.estop),
        estop=machine.mode == "estop",
        mode=machine.mode,
        mode_detail=machine.detail,
        loop=loop,
        errors=ErrorCounters(
            bad_checksum=c.bad_checksum,
            bad_length=c.bad_length,
            junk_bytes=c.junk_bytes,
            link_losses=c.losses,
            handshake_failures=c.handshake_failures,
            bad_commands=bad_commands,
        ),
        baud=lk.baud,
    )


_DIAG_FIELDS = tuple(f.name for f in dataclasses.fields(ControllerDiag))


def controller_msg(name: str, d: ControllerDiag) -> ControllerMsg:
    """Every field of the dataclass (ControllerMsg is derived from it), floats made finite."""
    values: dict[str, Any] = {}
    for k in _DIAG_FIELDS:
        v = getattr(d, k)
        values[k] = _fin(v) if isinstance(v, float) else v
    return ControllerMsg(name=name, **values)


def localization_msg(s: HeadingFixState | None) -> LocalizationMsg | None:
    return None if s is None else LocalizationMsg(**dataclasses.asdict(s))


def nav_msg(now: float, m: ModeMachine, out: Output) -> Nav:
    g = m.goal
    diag = out.nav_diag if g is not None else None
    res = m.last_result
    cov = m.nav_cov if g else None
    return Nav(
        t=now,
        state="idle" if g is None else "paused" if m.mode == "paused" else "navigating",
        goal=GoalMsg(
            id=g.id,
            x=g.x,
            y=g.y,
            tolerance=g.tolerance,
            radius=g.radius,
            travelled=g.travelled,
            radius_growth=g.arrival.grow_with_path,
            k_sigma=g.arrival.k_sigma,
        )
        if g
        else None,
        distance=m.goal_distance if g else None,
        pose=list(m.nav_pose) if g and m.nav_pose else None,
        pose_cov=[[float(v) for v in row] for row in cov] if cov is not None else None,
        pose_sigma=position_sigma(cov) if cov is not None else None,
        u=out.nav_u,
        w=out.nav_w,
        controllers=[controller_msg(n, d) for n, d in diag.controllers.items()] if diag else [],
        system_energy=_fin(diag.system_energy) if diag is not None else None,
        phase_change=bool(diag.phase_change) if diag is not None else False,
        localization=localization_msg(diag.heading_fix) if diag is not None else None,
        elapsed=now - g.started if g else None,
        last_result=GoalResult(
            id=res.id,
            outcome=res.outcome,
            t=res.t,
            distance=res.distance,
            detail=res.detail,
            sigma=res.sigma,
            error_bound=res.error_bound,
            radius=res.radius,
        )
        if res
        else None,
    )


def info_msg(
    cfg: BridgeConfig, prefix: str, ident: SyncReply | None, params: RobotParams | None
) -> Info:
    return Info(
        name=cfg.robot.name,
        key_prefix=prefix,
        robot=identity_msg(ident),
        robot_params=params.name if params else None,
        versions=Versions(
            bridge=_version("pioneer-bridge"),
            schema_version=SCHEMA_VERSION,
            zenoh=_version("eclipse-zenoh"),
            python=platform.python_version(),
        ),
        config=cfg.model_dump(mode="json"),
        keys={k: f"{prefix}/{k}" for k in KEYS},
    )
