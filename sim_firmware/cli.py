"""`pioneer-sim`: the bundled robot-firmware emulator on a pty or a TCP port.

Prints exactly one line on stdout when ready, `PTY <path>` or `TCP <host>:<port>` (flushed);
everything else goes to stderr. Exit 0 on SIGINT/SIGTERM. Unplug simulation: SIGUSR1 (see
`sim_firmware.transport`).
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from control.sonar_beam import MODELS as SONAR_MODELS
from protocol.errors import ProtocolError
from protocol.geometry import params_for
from protocol.packets import SyncReply

from .firmware import Firmware
from .transport import PtyEndpoint, Runner, SimClock, TcpEndpoint
from .world import BUNDLED_WORLDS, load_world

DEFAULT_TCP = "127.0.0.1:8101"  # MobileSim's port (§7.1)
ROBOTS = ("p2dx", "p3dx", "p3dx-sh")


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
        "--world", required=True, help=f"bundled world ({', '.join(BUNDLED_WORLDS)}) or JSON file"
    )
    mode = p.add_mutually_exclusive_group(required=True)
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


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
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
        world = load_world(args.world)
    except (ValueError, OSError) as e:
        parser.error(f"--world: {e}")
    try:
        params = params_for(args.robot)
    except ProtocolError as e:
        parser.error(str(e))

    from .robot import SimRobot  # import here: numpy-heavy, not needed for --help

    robot = SimRobot(
        world, params, seed=args.seed, noise=args.noise == "on", sonar_model=args.sonar_model
    )
    tcp = args.tcp is not None
    name = args.identity_name or ("MobileSim" if tcp else "pioneer-sim")
    clock = SimClock(args.time_scale)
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
    )
    endpoint: PtyEndpoint | TcpEndpoint
    if tcp:
        host, port = args.tcp
        endpoint = TcpEndpoint(host, port)
        try:
            where = endpoint.open()
        except OSError as e:
            print(f"pioneer-sim: cannot listen on {host}:{port}: {e}", file=sys.stderr)
            return 1
        ready = f"TCP {where}"
    else:
        endpoint = PtyEndpoint(args.link)
        try:
            where = endpoint.open()
        except OSError as e:
            print(f"pioneer-sim: cannot create pty/link: {e}", file=sys.stderr)
            return 1
        ready = f"PTY {where}"
    logging.getLogger("sim_firmware").info(
        "world %s, robot %s, sonar model %s, identity %r (%s layout), time scale %g, seed %d",
        world.name,
        params.name,
        args.sonar_model,
        name,
        "MobileSim" if fw.mobilesim else "ARCOS",
        args.time_scale,
        args.seed,
    )
    runner = Runner(
        fw, endpoint, clock, paced=args.baud is not None, unplug_seconds=args.unplug_seconds
    )
    return runner.run(ready)


if __name__ == "__main__":
    sys.exit(main())
