"""The daemon's given map (``nav.map`` / ``pioneer-bridge run --map FILE``): loaded once, at
start, with the one loader (``control.mapfile``), and what the daemon reads from it: the walls
and points for the planned navigator (planning and MCL on it), the start pose (the map's home),
and the goals by name.

* A MobileRobots ``.map`` (Mapper3, ARNL, MobileSim): ``control.mapfile.load_map``; its home is
  the first RobotHome (else Dock), its goals the ``Goal``/``GoalWithHeading`` Cairns.
* A project world ``.json`` (the emulator's format): parsed by the lab's world loader
  (``sim_firmware.world``, looked up by name only for such a file, so a robot with only the
  onboard packages reads ``.map`` files); its ``start`` is the home and its ``goal`` the goal
  named ``goal``.

A malformed file refuses the start: ``MapError`` (a ``ConfigError``) names the file, the line
and what was expected (``control.mapfile.MapFormatError``), and ``check-config`` reports it too.
"""

from __future__ import annotations

import importlib
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from control.mapfile import MapData, MapFormatError, MapObject, load_map
from control.mcl import MclConfig
from control.navigator import NavigatorConfig
from control.perception import SonarPoseLike
from control.planned import PlannedNavigator, make_navigator
from protocol.angles import wrap_angle

from .config import ConfigError
from .messages import GoalCmd, InitialPoseCmd, InitialPoseReply

log = logging.getLogger(__name__)

Pose = tuple[float, float, float]
WORLD_MODULE = "sim_firmware.world"  # the lab's world loader, for .json worlds only


class MapError(ConfigError):
    """A map that cannot be used; the message names the file (and line) and what is wrong."""


@dataclass(frozen=True)
class NavMap:
    """A loaded map: ``data`` (segments and points in m, map frame) for the navigator."""

    data: MapData
    path: str

    @property
    def goals(self) -> dict[str, Pose]:
        return self.data.goals

    @property
    def home(self) -> Pose | None:
        return self.data.home

    def start_pose(self) -> Pose:
        """The map's home, else the origin (logged: the robot must then start at (0, 0, 0) of
        the map, or be given ``cmd/initial_pose``)."""
        home = self.home
        if home is not None:
            return home
        log.warning(
            "map %s has no home (RobotHome/Dock): starting at the map origin (0, 0, 0); "
            "put cmd/initial_pose if the robot is elsewhere",
            self.path,
        )
        return (0.0, 0.0, 0.0)

    def goal_named(self, name: str) -> tuple[float, float] | str:
        """The (x, y) of the map goal ``name``, or why there is none (the names it has)."""
        g = self.goals.get(name)
        if g is not None:
            return (g[0], g[1])
        names = ", ".join(repr(n) for n in self.goals) or "none"
        return f"unknown goal {name!r} in map {Path(self.path).name}; its goals: {names}"

    def describe(self) -> str:
        d = self.data
        home = self.home
        where = (
            f"home ({home[0]:.2f}, {home[1]:.2f}, {math.degrees(home[2]):.0f} deg)"
            if home
            else "no home"
        )
        return (
            f"{len(d.segments)} lines, {len(d.points)} points, {len(self.goals)} goals "
            f"({', '.join(self.goals) or '-'}), {where}"
        )


def _from_world(path: Path) -> MapData:
    """A project world JSON as map data (its start = RobotHome, its goal = Goal 'goal')."""
    try:
        world_mod = importlib.import_module(WORLD_MODULE)
    except ImportError as e:
        raise MapError(
            f"map {path}: a world .json needs the lab package ({WORLD_MODULE}: {e}); "
            "give a MobileRobots .map instead"
        ) from None
    w = world_mod.load_world(path)
    sx, sy, sth = (float(v) for v in w.start)
    objects = [MapObject("RobotHome", "start", (sx, sy, sth))]
    if w.goal is not None:
        objects.append(MapObject("Goal", "goal", (float(w.goal[0]), float(w.goal[1]), 0.0)))
    segs = tuple((float(a), float(b), float(c), float(d)) for a, b, c, d in w.segments)
    return MapData(segments=segs, points=(), objects=tuple(objects), source=str(path))


def load_nav_map(path: str | Path) -> NavMap:
    """Load ``path`` (``.map`` or world ``.json``); ``MapError`` if unreadable or malformed."""
    p = Path(path)
    try:
        data = _from_world(p) if p.suffix.lower() == ".json" else load_map(p)
    except MapFormatError as e:
        raise MapError(f"invalid map (nav.map): {e}") from None
    except OSError as e:
        raise MapError(f"cannot read map {p}: {e.strerror or e}") from None
    except ValueError as e:  # WorldFormatError and the world's own checks
        raise MapError(f"invalid map (nav.map): {e}") from None
    if not data.segments and not data.points:
        raise MapError(f"invalid map (nav.map): {p}: no LINES and no DATA points (empty map)")
    return NavMap(data, str(p))


class MapContext:
    """What the daemon does with its map (or without one): build the navigator with it, name
    goals, re-initialise localisation. ``navmap`` None = no map (paper or planned mode)."""

    def __init__(self, navmap: NavMap | None, mode: str) -> None:
        self.navmap = navmap
        self.mode = mode
        self.frame = "map" if navmap is not None else "odom"
        self.pose: Pose | None = None  # the initial pose in force (map frame)
        self.sigma: tuple[float, float, float] | None = None
        if navmap is not None:
            self.pose = navmap.start_pose()
            log.info(
                "map %s: %s; starting pose (%.2f, %.2f, %.0f deg)",
                navmap.path,
                navmap.describe(),
                self.pose[0],
                self.pose[1],
                math.degrees(self.pose[2]),
            )

    def make(self, config: NavigatorConfig, sonar_poses: Sequence[SonarPoseLike]) -> Any:
        """The navigator for ``nav.mode``: with the map (planning + MCL on it) and the initial
        pose in force."""
        nav = make_navigator(
            self.mode,
            config,
            sonar_poses=sonar_poses,
            map_data=self.navmap.data if self.navmap is not None else None,
            initial_pose=self.pose,
        )
        if isinstance(nav, PlannedNavigator) and self.pose is not None and self.sigma:
            nav.set_initial_pose(self.pose, self.sigma)
        return nav

    def goal_xy(self, cmd: GoalCmd) -> tuple[float, float] | str:
        """(x, y) of a goal command (nav frame), or why it is refused (a name without a map,
        an unknown name)."""
        if cmd.name is None:
            assert cmd.x is not None and cmd.y is not None
            return (cmd.x, cmd.y)
        if self.navmap is None:
            return f"goal {cmd.name!r} by name needs a map (nav.map, run --map FILE)"
        return self.navmap.goal_named(cmd.name)

    def initial_pose(self, cmd: InitialPoseCmd, navigator: Any) -> InitialPoseReply:
        """Re-seed MCL around the pose (now, or when the navigator is built at link-up)."""
        if self.navmap is None:
            return InitialPoseReply(
                accepted=False,
                reason="no map: an initial pose is for localisation on a given map "
                "(nav.map, run --map FILE)",
            )
        mcl = navigator.cfg.mcl if isinstance(navigator, PlannedNavigator) else MclConfig()
        default = mcl.init_sigma
        sigma = (
            cmd.sigma_x or default[0],
            cmd.sigma_y or default[1],
            cmd.sigma_theta or default[2],
        )
        pose = (cmd.x, cmd.y, wrap_angle(cmd.theta))
        self.pose, self.sigma = pose, sigma
        if isinstance(navigator, PlannedNavigator):
            navigator.set_initial_pose(pose, sigma)
        return InitialPoseReply(accepted=True, pose=list(pose), sigma=list(sigma))


__all__ = ["MapContext", "MapError", "NavMap", "load_nav_map"]
