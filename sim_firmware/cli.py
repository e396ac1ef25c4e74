"""`pioneer-sim`: the bundled robot-firmware emulator on a pty or a TCP port.

Prints exactly one line on stdout when ready, `PTY <path>` or `TCP <host>:<port>` (flushed;
with several robots `TCP <host>:<port1> <host>:<port2> ...`); everything else goes to stderr.
Exit 0 on SIGINT/SIGTERM, the client's code on SIM_EXIT. Unplug simulation: SIGUSR1 (see
`sim_firmware.transport`).

MobileSim's conventions are accepted beside our flags (docs/mobilesim.md): `-m MAP` (= --world),
`-r MODEL[:NAME]` (repeatable: one robot each, on consecutive TCP ports from `-p PORT`,
default 8101), `-p PORT`. Any of them without --pty/--tcp selects TCP on 127.0.0.1.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Sequence

from control.clock import ScaledClock
from control.sonar_beam import MODELS as SONAR_MODELS
from protocol.errors import ProtocolError
from protocol.geometry import ROBOT_PARAMS, params_for
from protocol.packets import SyncReply

from .firmware import MOBILESIM_NAMES, Firmware
from .transport import Endpoint, PtyEndpoint, Runner, TcpEndpoint
from .world import BUNDLED_WORLDS, RobotObstacles, World, load_world

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8101  # MobileSim's port (§7.1)
DEFAULT_TCP = f"{DEFAULT_HOST}:{DEFAULT_PORT}"
ROBOTS = tuple(sorted(ROBOT_PARAMS))  # every geometry the daemon knows (its SYNC2 subclass)
ROBOT_SPACING = 1.0  # m: robots without their own RobotHome stand this far apart, side by side


def _robot_spec(text: str) -> tuple[str, str | None]:
    model, sep, name = text.partition(":")
    if model not in ROBOTS:
        raise argparse.ArgumentTypeError(f"model {model!r}: expected one of {', '.join(ROBOTS)}")
    if sep and not name:
        raise argparse.ArgumentTypeError(f"empty robot name in {text!r}")
    return model, name or None


def _start(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        vals = [float(v) for v in parts]
    except ValueError:
        vals = []
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"expected X,Y,TH (three numbers), got {text!r}")
    return vals[0], vals[1], vals[2]


def _version() -> str:
    from importlib import metadata

    try:
        return f"pioneer-bridge {metadata.version('pioneer-bridge')}"
    except metadata.PackageNotFoundError:
        return "pioneer-bridge (not installed)"


def _host_port(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    try:
        p = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"port {port!r} is not a number") from None
    if not 0 <= p <= 65535:
        raise argparse.ArgumentTypeError(f"port {p} outside 0..65535")
    return host, p


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return v


def _non_negative(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="pioneer-sim",
        description="Pioneer robot firmware emulator (ARCOS / MobileSim protocol) on a pty or TCP.",
        epilog="SIGUSR1 unplugs the link for --unplug-seconds (pty: the --link path vanishes "
        "and comes back on a new pty); SIGUSR2 plugs it back at once. SIGINT/SIGTERM exit 0.",
    )
    p.add_argument(
        "--world",
        help=f"bundled world ({', '.join(BUNDLED_WORLDS)}), JSON file or MobileRobots .map file",
    )
    p.add_argument("-m", "--map", dest="map", metavar="MAP", help="MobileSim: = --world MAP")
    p.add_argument(
        "--start",
        type=_start,
        metavar="X,Y,TH",
        help="start pose of the (first) robot, in the world's units: mm,mm,deg for a .map, "
        "m,m,deg otherwise (default: the world's start / the map's RobotHome)",
    )
    p.add_argument(
        "-r",
        "--robot-spec",
        dest="robot_specs",
        action="append",
        type=_robot_spec,
        metavar="MODEL[:NAME]",
        help="MobileSim: add a robot (repeatable; TCP ports PORT, PORT+1, ...)",
    )
    p.add_argument(
        "-p", "--port", type=int, metavar="PORT", help=f"MobileSim: first TCP port ({DEFAULT_PORT})"
    )
    p.add_argument(
        "--laser",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="simulated SICK LMS200 (MobileSim laser commands, 0x61 packets); default on over "
        "TCP with a MobileSim/AMRISim identity, off on a pty (a scan does not fit 9600 baud)",
    )
    p.add_argument(
        "--sim-exit",
        choices=("honour", "ignore"),
        default="honour",
        help="SIM_EXIT from a client: exit with its code like MobileSim (default) or ignore it",
    )
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--pty", action="store_true", help="serve on a new pseudo-terminal")
    mode.add_argument(
        "--tcp",
        nargs="?",
        const=DEFAULT_TCP,
        type=_host_port,
        metavar="HOST:PORT",
        help=f"serve on TCP like MobileSim (default {DEFAULT_TCP}; port 0 = any free port)",
    )
    p.add_argument("--link", help="with --pty: stable symlink to the pty (removed on exit)")
    p.add_argument(
        "--time-scale",
        type=_positive,
        default=1.0,
        metavar="K",
        help="simulated time runs K times faster than real time (default 1)",
    )
    p.add_argument("--seed", type=int, default=1, help="RNG seed (default 1)")
    p.add_argument("--robot", choices=ROBOTS, default="p3dx-sh", help="robot model")
    p.add_argument("--version", action="version", version=f"%(prog)s: {_version()}")
    p.add_argument("--noise", choices=("on", "off"), default="on", help="sensor/odometry noise")
    p.add_argument(
        "--sonar-model",
        choices=SONAR_MODELS,
        default="cone",
        help="sonar beam model: cone (15 deg, 5 rays, default), ray (one axis ray, as MobileSim), "
        "polaroid (Polaroid 6500 lobe, specular loss, corners); see docs/sonar-models.md",
    )
    p.add_argument(
        "--sip-period",
        type=_positive,
        default=0.1,
        metavar="S",
        help="SIP cycle in simulated seconds (default 0.1)",
    )
    p.add_argument(
        "--sonar-schedule",
        choices=("all", "firmware"),
        default="all",
        help="all 16 sonar per SIP (MobileSim) or a few per SIP in firing order",
    )
    p.add_argument(
        "--baud",
        type=int,
        default=None,
        metavar="B",
        help="pace output like a UART at B baud (10 bits/byte); HOSTBAUD switches it",
    )
    p.add_argument(
        "--identity-name",
        default=None,
        metavar="NAME",
        help="SYNC2 robot name (default: MobileSim over TCP, pioneer-sim on a pty); "
        "MobileSim/AMRISim selects the MobileSim SIP layout",
    )
    p.add_argument(
        "--watchdog",
        type=_non_negative,
        default=2.0,
        metavar="S",
        help="communication watchdog in simulated s (default 2; 0 = off)",
    )
    p.add_argument(
        "--unplug-seconds",
        type=_non_negative,
        default=3.0,
        metavar="S",
        help="how long SIGUSR1 unplugs the link, real seconds (default 3)",
    )
    p.add_argument(
        "--pose-log-period",
        type=_non_negative,
        default=1.0,
        metavar="S",
        help="log the true pose every S simulated seconds (default 1; 0 = off)",
    )
    p.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    return p


def _start_poses(
    world: World, n: int, start: tuple[float, float, float] | None, map_units: bool
) -> list[tuple[float, float, float]]:
    """Start pose per robot (SI): --start (map units) or the world's start for robot 1; the
    others stand ROBOT_SPACING apart to the left of it, facing the same way."""
    if start is not None:
        k = 0.001 if map_units else 1.0
        x, y, th = start[0] * k, start[1] * k, math.radians(start[2])
    else:
        x, y, th = world.start
    left = (-math.sin(th), math.cos(th))
    return [
        (x + i * ROBOT_SPACING * left[0], y + i * ROBOT_SPACING * left[1], th) for i in range(n)
    ]


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.world and args.map:
        parser.error("give the world once: --world or -m")
    world_arg = args.world or args.map
    if not world_arg:
        parser.error("a world is needed: --world WORLD or -m MAP")
    mobilesim_flags = args.map is not None or args.robot_specs or args.port is not None
    if args.pty and (args.port is not None or len(args.robot_specs or ()) > 1):
        parser.error("-p and several -r robots need TCP (not --pty)")
    if not args.pty and args.tcp is None:
        if not mobilesim_flags:
            parser.error("one of the arguments --pty --tcp is required (or MobileSim's -m/-r/-p)")
        args.tcp = (DEFAULT_HOST, DEFAULT_PORT if args.port is None else args.port)
    elif args.tcp is not None and args.port is not None:
        args.tcp = (args.tcp[0], args.port)
    if args.port is not None and not 0 <= args.port <= 65535:
        parser.error(f"-p {args.port} outside 0..65535")
    if args.link and not args.pty:
        parser.error("--link needs --pty")
    if args.baud is not None and args.baud <= 0:
        parser.error("--baud must be > 0")
    if args.identity_name is not None and not 0 < len(args.identity_name) <= 19:
        parser.error("--identity-name must be 1..19 characters (§9.1 #12)")
    logging.basicConfig(
        level=args.log_level,
        stream=sys.stderr,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    try:
        world = load_world(world_arg)
    except (ValueError, OSError) as e:
        parser.error(f"--world: {e}")
    specs: list[tuple[str, str | None]] = args.robot_specs or [(args.robot, None)]
    try:
        models = [params_for(m) for m, _ in specs]
    except ProtocolError as e:
        parser.error(str(e))

    from .laser import seeded_laser  # here: numpy-heavy, not needed for --help
    from .robot import SimRobot

    tcp = args.tcp is not None
    name = args.identity_name or ("MobileSim" if tcp else "pioneer-sim")
    laser_on = args.laser if args.laser is not None else tcp and name.lower() in MOBILESIM_NAMES
    clock = ScaledClock(args.time_scale)
    is_map = str(world_arg).lower().endswith(".map")
    poses = _start_poses(world, len(specs), args.start, is_map)
    obstacles = RobotObstacles() if len(specs) > 1 else None
    pairs: list[tuple[Firmware, Endpoint]] = []
    wheres: list[str] = []
    for i, ((_, rname), params, pose) in enumerate(zip(specs, models, poses, strict=True)):
        view = world.shared(obstacles, i) if obstacles is not None else world
        if pose != world.start:
            view = view.with_start(pose)
        seed = args.seed + i
        robot = SimRobot(
            view, params, seed=seed, noise=args.noise == "on", sonar_model=args.sonar_model
        )
        if obstacles is not None:
            obstacles.add(i, robot, params.radius)
        laser = seeded_laser(seed, args.noise == "on") if laser_on else None
        fw = Firmware(
            robot,
            params,
            SyncReply(name, "Pioneer", params.name),
            sip_period=args.sip_period,
            watchdog=args.watchdog,
            sonar_schedule=args.sonar_schedule,
            transport="tcp" if tcp else "serial",
            autobaud=2,  # §2.6: MS sends 2 too; ARIA never switches baud over TCP
            host_baud=args.baud or 9600,
            pose_log_period=args.pose_log_period,
            start_time=clock.now(),
            laser=laser,
            honour_sim_exit=args.sim_exit == "honour",
            label=(rname or f"robot{i + 1}") if len(specs) > 1 else "",
        )
        endpoint: PtyEndpoint | TcpEndpoint
        if tcp:
            host, port = args.tcp
            port = port + i if port else 0
            endpoint = TcpEndpoint(host, port)
            try:
                wheres.append(endpoint.open())
            except OSError as e:
                print(f"pioneer-sim: cannot listen on {host}:{port}: {e}", file=sys.stderr)
                for _, ep in pairs:
                    ep.close()
                return 1
        else:
            endpoint = PtyEndpoint(args.link)
            try:
                wheres.append(endpoint.open())
            except OSError as e:
                print(f"pioneer-sim: cannot create pty/link: {e}", file=sys.stderr)
                return 1
        pairs.append((fw, endpoint))
        logging.getLogger("sim_firmware").info(
            "robot %d %s%s at (%.3f, %.3f, %.1f deg) on %s: world %s, sonar model %s, "
            "identity %r (%s layout), laser %s, time scale %g, seed %d",
            i + 1,
            params.name,
            f" {rname!r}" if rname else "",
            pose[0],
            pose[1],
            math.degrees(pose[2]),
            wheres[-1],
            world.name,
            args.sonar_model,
            name,
            "MobileSim" if fw.mobilesim else "ARCOS",
            "on" if laser is not None else "off",
            args.time_scale,
            seed,
        )
    ready = ("TCP " if tcp else "PTY ") + " ".join(wheres)
    (fw0, ep0), *more = pairs
    runner = Runner(
        fw0,
        ep0,
        clock,
        paced=args.baud is not None,
        unplug_seconds=args.unplug_seconds,
        more=more,
    )
    return runner.run(ready)


if __name__ == "__main__":
    sys.exit(main())
