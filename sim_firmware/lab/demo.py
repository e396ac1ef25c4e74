"""`pioneer-bridge demo`: the paper's experiment through the whole stack, as a user would run it.

emulator subprocess (office world, pty, time-scaled) <- pty -> daemon subprocess <- Zenoh ->
this process (a separate session): send the goal (5 m, 5.5 m), show progress, record telemetry,
then print Table I beside the paper's and write Figs. 8-10 (sim_firmware.lab.plots) to ``out_dir``.

``nav="planned"`` (the default): the office world is written as a MobileRobots ``.map``
(``sim_firmware.world.map_text``: its walls as LINES, the start as RobotHome, the paper's goal as
the Cairn ``Goal1``); the emulator drives in that map and the daemon gets it (``--map``: the
planned navigator plans and localises on it); the goal is sent by its name, and Fig. 10 draws the
daemon's occupancy grid (``<p>/map``) and planned path (``<p>/path``). ``nav="paper"``: the
paper's reactive navigator on the bundled office world, goal by coordinates.
"""

from __future__ import annotations

import contextlib
import queue
import re
import sys
import tempfile
import time
from pathlib import Path

import zenoh

from bridge.goal_cli import Follower, submit_goal
from bridge.record import MCAP_HINT, McapRecorder, Tap
from bridge.runreport import Recording
from bridge.zconf import client_config
from sim_firmware.launch import daemon_argv, emulator_argv, free_port, launch
from sim_firmware.world import load_world, map_text

from .runreport import report

GOAL = (5.0, 5.5)  # paper Sec. V
PREFIX = "pioneer/demo"
GOAL_NAME = "Goal1"  # the paper's goal as a Cairn of the demo's map


def _true_path(sim_log: str) -> list[tuple[float, float, float, float]]:
    pat = re.compile(r"TRUE_POSE t=(\S+) x=(\S+) y=(\S+) th=(\S+)")
    return [tuple(map(float, m)) for m in pat.findall(sim_log)]  # type: ignore[misc]


def _open_mcap(path: Path) -> McapRecorder | None:
    """The demo's recording, when the [viz] extra (foxglove-sdk) is installed."""
    try:
        return McapRecorder(path)
    except ImportError:
        return None


def run_demo(
    *,
    time_scale: float = 5.0,
    out_dir: str = "demo-output",
    seed: int = 1,
    rate: float = 10.0,
    timeout: float = 150.0,
    nav: str = "planned",
) -> int:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    logdir = Path(tempfile.mkdtemp(prefix="pioneer-demo-"))
    sim_log, daemon_log = logdir / "emulator.log", logdir / "daemon.log"
    world_arg, map_args = "office", []
    if nav == "planned":
        mp = logdir / "office.map"
        mp.write_text(map_text(load_world("office"), {GOAL_NAME: (*GOAL, 0.0)}))
        world_arg, map_args = str(mp), ["--map", str(mp)]
        what = f"planned navigation on the office world given as a map ({mp.name})"
    else:
        what = "the paper's reactive navigator, office world"
    print(f"pioneer-bridge demo: {what}, time x{time_scale:g}, logs in {logdir}")
    argv = emulator_argv(
        world=world_arg, seed=seed, time_scale=time_scale, extra=["--pose-log-period", "0.1"]
    )
    sim = launch("emulator", argv, sim_log)
    sim_t0_ns = time.time_ns()
    procs = [sim]
    try:
        line = sim.ready(30.0) or ""
        if not line.startswith("PTY "):
            print(f"emulator failed to start: {line!r}; see {sim_log}", file=sys.stderr)
            return 1
        pty = line.split(" ", 1)[1]
        ep = f"tcp/127.0.0.1:{free_port()}"
        # the link-loss bound stays 1 real s at any time scale (the daemon's clock is scaled:
        # its default 1 s is 0.2 real s at x5, which a loaded machine can stall for)
        env = {
            "PIONEER_BRIDGE_GOAL_TIMEOUT": str(timeout),
            "PIONEER_BRIDGE_LINK_SIP_TIMEOUT": str(min(max(time_scale, 1.0), 10.0)),
        }
        argv = daemon_argv(
            pty, name="demo", listen=ep, time_scale=time_scale, rate=rate, extra=map_args
        )
        daemon = launch("daemon", argv, daemon_log, env=env, stdout=False)
        procs.append(daemon)
        print(f"emulator on {pty}; daemon (pid {daemon.pid}) on Zenoh {ep}, keys {PREFIX}/*")
        mcap = _open_mcap(out / "demo.mcap")
        rec, code, _ = _drive(ep, time_scale, timeout, mcap, GOAL_NAME if map_args else None)
        if code != 0:
            print(f"demo failed; daemon log: {daemon_log}", file=sys.stderr)
            return code
    finally:
        for p in reversed(procs):
            p.stop(timeout=5.0)

    # --- Table I + figures (the same path as `pioneer-bridge plot RUN.mcap`) ----------------
    rec.truth = _true_path(sim_log.read_text(errors="replace"))
    if mcap is not None:
        mcap.add_truth(rec.truth, sim_t0_ns, time_scale)
        mcap.close()
    map_name = "office.map" if map_args else None
    outcome, files = report(rec, out, world_name="office", seed=seed, map_name=map_name)
    if mcap is not None:
        files.append(mcap.path.name)
    print(f"outcome: {outcome}; wrote {', '.join(files)} to {out}/")
    if mcap is None:
        print(f"no MCAP recording: foxglove-sdk is not installed; {MCAP_HINT}")
    # arrived by the estimate; reached_uncertain says its uncertainty exceeds the tolerance
    return 0 if outcome in ("reached", "reached_uncertain") else 1


def _drive(
    ep: str, scale: float, timeout: float, mcap: McapRecorder | None, goal_name: str | None
) -> tuple[Recording, int, str]:
    rec = Recording()
    with zenoh.open(client_config([ep])) as session:
        tap = Tap(session, PREFIX)
        inbox = tap.inbox  # odom, sonar, status, nav, and in planned mode map, path

        def take(key: str, raw: bytes, ns: int) -> None:
            rec.add(key, raw)
            if mcap is not None:
                mcap.feed(key, raw, ns)

        try:
            end = time.monotonic() + 30.0
            while rec.status is None or rec.status.link != "connected" or not rec.odom:
                if time.monotonic() > end:
                    print("daemon did not connect to the emulator", file=sys.stderr)
                    return rec, 1, ""
                with contextlib.suppress(queue.Empty):
                    take(*inbox.get(timeout=0.2))
            st = rec.status
            robot = st.robot.subclass if st.robot else "?"
            named = f"{goal_name!r} = " if goal_name else ""
            print(
                f"robot {robot} connected, battery {st.battery_v or 0:.1f} V; "
                f"sending goal {named}({GOAL[0]:g}, {GOAL[1]:g}) over Zenoh"
            )
            rec.clear_telemetry()
            reply = submit_goal(session, PREFIX, *GOAL, None, name=goal_name)
            if reply is None or not reply.accepted or reply.id is None:
                print(f"goal not accepted: {reply}", file=sys.stderr)
                return rec, 1, ""
            print(f"goal {reply.id} accepted")
            follower = Follower(reply.id, sys.stdout)
            end = time.monotonic() + timeout / scale + 30.0
            while time.monotonic() < end:
                try:
                    key, raw, ns = inbox.get(timeout=0.5)
                except queue.Empty:
                    continue
                take(key, raw, ns)
                if key == "nav":
                    outcome = follower.feed(rec.nav[-1])
                    if outcome is not None:
                        res = follower.result
                        why = f" ({res.detail})" if res is not None and res.detail else ""
                        print(f"\ngoal {reply.id}: {outcome}{why}")
                        return rec, 0, outcome
            print("\ndemo timed out", file=sys.stderr)
            return rec, 1, ""
        finally:
            tap.close()
