"""`pioneer-bridge run|calibrate|demo|plot|schema|check-config`."""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import os
import signal
import sys
import threading
from collections.abc import Sequence
from types import FrameType
from typing import Any

from .access import access_json5, exposure_warning
from .config import BridgeConfig, ConfigError, example_toml, load_config
from .logsetup import setup_logging
from .version import control_build

log = logging.getLogger("bridge")
DEMO_MODULE = "sim_firmware.lab.demo"  # the lab, not installed on a robot
REPORT_MODULE = "sim_firmware.lab.runreport"  # Table I and figures of a recording (the lab)


def _cli_overrides(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    over: dict[str, dict[str, Any]] = {}

    def put(sec: str, key: str, value: Any) -> None:
        if value is not None:
            over.setdefault(sec, {})[key] = value

    put("robot", "port", args.port)
    put("robot", "name", args.name)
    put("robot", "baud", args.baud)
    put("zenoh", "listen", args.listen)
    put("zenoh", "connect", args.connect)
    put("zenoh", "key_prefix", args.key_prefix)
    put("loop", "rate", args.rate)
    put("loop", "time_scale", args.time_scale)
    put("log", "level", args.log_level)
    put("nav", "map", args.map)
    return over


def _add_run_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE", help="TOML config file")
    p.add_argument("--port", metavar="URL", help="serial device, pty path or socket://host:port")
    p.add_argument("--name", metavar="NAME", help="robot name; key prefix pioneer/NAME")
    p.add_argument("--baud", type=int, help="connect baud rate (default 9600)")
    p.add_argument("--listen", metavar="ENDPOINT", action="append", help="Zenoh listen endpoint")
    p.add_argument("--connect", metavar="ENDPOINT", action="append", help="Zenoh connect endpoint")
    p.add_argument("--key-prefix", metavar="KEY", help="override the pioneer/NAME key prefix")
    p.add_argument("--rate", type=float, metavar="HZ", help="control loop rate (1..50 Hz)")
    p.add_argument("--time-scale", type=float, metavar="K", help="simulated seconds per second")
    p.add_argument("--log-level", choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    p.add_argument(
        "--map",
        metavar="FILE",
        help="a given map (MobileRobots .map or world .json; = nav.map): planned navigation "
        "and localisation on it, start at its home, goals by name",
    )


def check_access(cfg: BridgeConfig) -> str | None:
    """Check the access files now (ConfigError, exit 2) and return an exposure warning, if any.
    The fragment itself (it may hold a password) is dropped, never printed."""
    try:
        access_json5(cfg.key_prefix, cfg.access)
    except ValueError as e:
        raise ConfigError(f"invalid configuration (access): {e}") from None
    return exposure_warning(cfg.zenoh.listen, cfg.access, cfg.zenoh.connect, cfg.zenoh.mode)


def zenoh_error_text(err: Exception, listen: Sequence[str]) -> str:
    """A Zenoh start-up error in words, without the Rust source locations it quotes."""
    import re

    text = re.sub(r"\s*at /\S+\.rs:\d+\.?", "", str(err)).strip(" .[]")
    if "Address already in use" in text:
        m = re.search(r"bound to (\S+?):?\s*\[", str(err))
        ep = m.group(1) if m else ", ".join(listen)
        return (
            f"zenoh endpoint {ep} is already in use (another pioneer-bridge, or another Zenoh "
            "peer, listens there). Stop that process, or give this daemon another endpoint: "
            "--listen tcp/127.0.0.1:PORT (or zenoh.listen in the config) and point the clients "
            "at it with --connect"
        )
    return f"zenoh: {text}"


def cmd_run(args: argparse.Namespace) -> int:
    import zenoh

    from .loop import Daemon  # heavy imports (zenoh, control) only when running

    cfg = load_config(args.config, cli=_cli_overrides(args))
    warning = check_access(cfg)
    setup_logging(cfg.log.level)
    if warning:
        log.warning("%s", warning)
    daemon = Daemon(cfg)

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        log.info("%s received, stopping", signal.Signals(signum).name)
        daemon.stop_event.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    log.info(
        "pioneer-bridge on %s, key prefix %s, zenoh %s listen=%s connect=%s, %g Hz, time x%g, "
        "control %s",
        cfg.robot.port,
        cfg.key_prefix,
        cfg.zenoh.mode,
        cfg.zenoh.listen,
        cfg.zenoh.connect,
        cfg.loop.rate,
        cfg.loop.time_scale,
        control_build(),
    )
    if cfg.access.enabled:
        log.info(
            "access control on (%s): operators %s, viewers %s, router %s",
            cfg.access.auth,
            cfg.access.operators,
            cfg.access.viewers,
            cfg.access.router or "-",
        )
    try:
        daemon.run()
    except zenoh.ZError as e:  # endpoint in use, router unreachable in client mode, ...
        log.error("%s", zenoh_error_text(e, cfg.zenoh.listen))
        return 1
    log.info("stopped")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    from control.calibration import CalibrationError

    from .calibrate import calibrate

    if args.save and args.config is None:
        print("pioneer-bridge calibrate: --save needs --config FILE", file=sys.stderr)
        return 2
    cfg = load_config(args.config, cli=_cli_overrides(args))
    setup_logging(cfg.log.level)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    print(
        f"spinning the robot on {cfg.robot.port} in place: {args.turns:g} turns at "
        f"{args.turn_rate:g} rad/s (Ctrl-C stops it)",
        file=sys.stderr,
    )
    try:
        c = calibrate(cfg, rate=args.turn_rate, turns=args.turns, timeout=args.timeout, stop=stop)
    except CalibrationError as e:
        print(f"pioneer-bridge calibrate: {e}", file=sys.stderr)
        return 1
    print(
        f"rotation factor {c.factor:.4f} (odometry reports {100 * c.wheelbase_error:+.2f} % of "
        f"every turn; {c.turns:.2f} turns, {c.samples} sweeps compared, residual "
        f"{c.residual:.3f} m, contrast {c.contrast:.1f}x)",
        file=sys.stderr,
    )
    literal = f"{c.factor:.4f}"
    if args.save:
        from .tomledit import save_value

        try:
            save_value(args.config, "nav", "rotation_factor", literal)
        except ConfigError as e:
            print(f"pioneer-bridge calibrate: not saved: {e}", file=sys.stderr)
            print(f"[nav]\nrotation_factor = {literal}")
            return 1
        print(f"saved nav.rotation_factor = {literal} in {args.config}", file=sys.stderr)
    print(f"[nav]\nrotation_factor = {literal}")
    return 0


def cmd_schema(args: argparse.Namespace) -> int:
    from .messages import all_schemas

    print(json.dumps(all_schemas(), indent=2))
    return 0


def cmd_check_config(args: argparse.Namespace) -> int:
    if args.file is None:  # the defaults, with the PIONEER_BRIDGE_* overrides in force
        from .config import ENV_PREFIX, env_overrides

        cfg = load_config(None)
        used = sorted(k for k in os.environ if k.startswith(ENV_PREFIX))
        text = example_toml(cfg)
        if env_overrides():
            head, body = text.split("\n", 1)
            text = f"{head}\n# environment overrides applied: {', '.join(used)}\n{body}"
        print(text, end="")
        return 0
    cfg = load_config(args.file)
    warning = check_access(cfg)
    where = ""
    if cfg.nav.map:
        from .navmap import load_nav_map  # a malformed map: MapError (exit 2), file and line

        where = f"; map {cfg.nav.map}: {load_nav_map(cfg.nav.map).describe()}"
    print(f"{args.file}: OK (key prefix {cfg.key_prefix}{where})")
    if warning:
        print(f"warning: {warning}")
    if args.show:
        print(json.dumps(cfg.model_dump(mode="json"), indent=2))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The demo lives in the lab (sim_firmware/lab/demo.py); looked up by name only when run,
    so the daemon itself never imports the lab."""
    try:
        demo = importlib.import_module(DEMO_MODULE)
    except ImportError as e:
        log.error("the demo needs the lab package (%s): %s", DEMO_MODULE, e)
        return 2
    return int(
        demo.run_demo(
            time_scale=args.time_scale,
            out_dir=args.out,
            seed=args.seed,
            rate=args.rate,
            timeout=args.timeout,
            nav=args.nav,
        )
    )


def cmd_plot(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .record import read_mcap

    try:
        report = importlib.import_module(REPORT_MODULE).report
    except ImportError as e:
        log.error("plot needs the lab package (%s): %s", REPORT_MODULE, e)
        return 2

    try:
        rec, _ = read_mcap(args.recording)
    except ImportError:
        print("pioneer-bridge plot needs the mcap reader: pip install 'pioneer-bridge[plot]'")
        return 2
    except OSError as e:
        raise ConfigError(f"cannot read {args.recording}: {e.strerror}") from None
    out = Path(args.out)
    try:
        outcome, files = report(rec, out, world_name=args.world, seed=0)
    except ValueError as e:
        print(f"pioneer-bridge plot: {args.recording}: {e}", file=sys.stderr)
        return 1
    print(f"outcome: {outcome or '-'}; wrote {', '.join(files)} to {out}/")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .version import add_version_flag

    ap = argparse.ArgumentParser(prog="pioneer-bridge", description=__doc__)
    add_version_flag(ap)
    sub = ap.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run the daemon")
    _add_run_flags(run)
    run.set_defaults(func=cmd_run)
    cal = sub.add_parser(
        "calibrate",
        help="spin the robot in place and print its nav.rotation_factor (wheelbase calibration)",
    )
    _add_run_flags(cal)
    cal.add_argument("--turn-rate", type=float, default=0.5, help="rad/s (default 0.5)")
    cal.add_argument("--turns", type=float, default=2.2, help="odometric turns (default 2.2)")
    cal.add_argument("--timeout", type=float, default=90.0, help="give up after (s, simulated)")
    cal.add_argument(
        "--save",
        action="store_true",
        help="also write the factor into the --config file ([nav] rotation_factor; other lines "
        "and comments kept)",
    )
    cal.set_defaults(func=cmd_calibrate)
    sch = sub.add_parser("schema", help="print the JSON Schemas of every message")
    sch.set_defaults(func=cmd_schema)
    chk = sub.add_parser("check-config", help="validate a TOML file (no FILE: print defaults)")
    chk.add_argument("file", nargs="?", metavar="FILE")
    chk.add_argument("--show", action="store_true", help="print the effective config")
    chk.set_defaults(func=cmd_check_config)
    demo = sub.add_parser("demo", help="emulator + daemon + the paper's goal, then Table I")
    demo.add_argument("--time-scale", type=float, default=5.0, metavar="K")
    demo.add_argument("--out", default="demo-output", metavar="DIR", help="plots folder")
    demo.add_argument("--seed", type=int, default=1)
    demo.add_argument("--rate", type=float, default=10.0, metavar="HZ")
    demo.add_argument("--timeout", type=float, default=150.0, help="simulated seconds")
    demo.add_argument(
        "--nav",
        choices=["planned", "paper"],
        default="planned",
        help="planned: the office world given as a map (--map), goal by name, grid and path in "
        "Fig. 10; paper: the paper's reactive navigator",
    )
    demo.set_defaults(func=cmd_demo)
    plot = sub.add_parser("plot", help="Table I and Figs. 8-10 from an MCAP recording")
    plot.add_argument("recording", metavar="RUN.mcap")
    plot.add_argument("--out", default="plots", metavar="DIR", help="output folder")
    plot.add_argument("--world", metavar="NAME", help="draw this world's walls in Fig. 10")
    plot.set_defaults(func=cmd_plot)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        rc: int = args.func(args)
    except ConfigError as e:
        print(f"pioneer-bridge: {e}", file=sys.stderr)
        return 2
    return rc


if __name__ == "__main__":
    sys.exit(main())
