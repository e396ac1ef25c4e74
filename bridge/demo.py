"""`pioneer-bridge demo`: the paper's experiment through the whole stack, as a user would run it.

emulator subprocess (office world, pty, time-scaled) <- pty -> daemon subprocess <- Zenoh ->
this process (a separate session): send the goal (5 m, 5.5 m), show progress, record telemetry,
then print Table I beside the paper's and write Figs. 8-10 (control.plots) to ``out_dir``.
"""

from __future__ import annotations

import contextlib
import math
import os
import queue
import re
import select
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from .goal_cli import Follower, submit_goal
from .messages import Nav, Odom, Sonar, Status
from .zconf import client_config

GOAL = (5.0, 5.5)  # paper Sec. V
PREFIX = "pioneer/demo"


@dataclass
class CtrlState:
    active: bool


@dataclass
class DiagView:
    """What control.plots reads from a diagnostics record, rebuilt from the `nav` messages."""

    system_energy: float
    phase_change: bool
    controllers: dict[str, CtrlState]


@dataclass
class Recording:
    odom: list[Odom] = field(default_factory=list)
    sonar_min: list[tuple[float, float]] = field(default_factory=list)  # (t, min range)
    nav: list[Nav] = field(default_factory=list)
    status: Status | None = None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _ready_line(p: subprocess.Popen[bytes], timeout: float) -> str:
    assert p.stdout is not None
    end, buf = time.monotonic() + timeout, b""
    while time.monotonic() < end and b"\n" not in buf:
        if select.select([p.stdout], [], [], 0.1)[0]:
            chunk = os.read(p.stdout.fileno(), 256)
            if not chunk:
                break
            buf += chunk
    return buf.decode(errors="replace").strip()


def _stop(p: subprocess.Popen[bytes]) -> None:
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)


def _true_path(sim_log: str) -> list[tuple[float, float, float, float]]:
    pat = re.compile(r"TRUE_POSE t=(\S+) x=(\S+) y=(\S+) th=(\S+)")
    return [tuple(map(float, m)) for m in pat.findall(sim_log)]  # type: ignore[misc]


def _moving(path: list[tuple[float, float, float, float]]) -> list[tuple[float, ...]]:
    """The part of the true path from the first to the last motion (the run itself)."""
    moved = [
        k
        for k in range(1, len(path))
        if abs(path[k][1] - path[k - 1][1]) + abs(path[k][2] - path[k - 1][2]) > 1e-4
    ]
    return list(path[moved[0] - 1 : moved[-1] + 1]) if moved else []


def _record(rec: Recording, key: str, raw: bytes, safety_sonars: tuple[int, ...]) -> None:
    if key == "odom":
        rec.odom.append(Odom.model_validate_json(raw))
    elif key == "sonar":
        s = Sonar.model_validate_json(raw)
        rec.sonar_min.append((s.t, min(s.ranges[i] for i in safety_sonars)))
    elif key == "nav":
        rec.nav.append(Nav.model_validate_json(raw))
    elif key == "status":
        rec.status = Status.model_validate_json(raw)


def run_demo(
    *,
    time_scale: float = 5.0,
    out_dir: str = "demo-output",
    seed: int = 1,
    rate: float = 10.0,
    timeout: float = 150.0,
) -> int:
    from control.metrics import compute_metrics
    from control.perception import PAPER_SONARS

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    logdir = Path(tempfile.mkdtemp(prefix="pioneer-demo-"))
    sim_log, daemon_log = logdir / "emulator.log", logdir / "daemon.log"
    py = sys.executable
    print(f"pioneer-bridge demo: office world, time x{time_scale:g}, logs in {logdir}")
    sim = subprocess.Popen(
        [
            py,
            "-m",
            "sim_firmware",
            "--world",
            "office",
            "--pty",
            "--time-scale",
            str(time_scale),
            "--seed",
            str(seed),
            "--pose-log-period",
            "0.1",
        ],
        stdout=subprocess.PIPE,
        stderr=sim_log.open("wb"),
    )
    procs = [sim]
    try:
        line = _ready_line(sim, 30.0)
        if not line.startswith("PTY "):
            print(f"emulator failed to start: {line!r}; see {sim_log}", file=sys.stderr)
            return 1
        pty = line.split(" ", 1)[1]
        ep = f"tcp/127.0.0.1:{_free_port()}"
        env = {**os.environ, "PIONEER_BRIDGE_GOAL_TIMEOUT": str(timeout)}
        daemon = subprocess.Popen(
            [
                py,
                "-m",
                "bridge",
                "run",
                "--port",
                pty,
                "--name",
                "demo",
                "--listen",
                ep,
                "--time-scale",
                str(time_scale),
                "--rate",
                str(rate),
            ],
            stdout=subprocess.DEVNULL,
            stderr=daemon_log.open("wb"),
            env=env,
        )
        procs.append(daemon)
        print(f"emulator on {pty}; daemon (pid {daemon.pid}) on Zenoh {ep}, keys {PREFIX}/*")
        rec, code, outcome = _drive(ep, time_scale, timeout, tuple(PAPER_SONARS))
        if code != 0:
            print(f"demo failed; daemon log: {daemon_log}", file=sys.stderr)
            return code
    finally:
        for p in reversed(procs):
            _stop(p)

    # --- Table I + figures ---------------------------------------------------------------------
    goal_t0 = rec.nav[0].t if rec.nav else rec.odom[0].t
    odo = [o for o in rec.odom if o.t >= goal_t0]
    mins = [m for t, m in rec.sonar_min if t >= goal_t0]
    # arrived by the estimate; reached_uncertain says its uncertainty exceeds the tolerance
    success = outcome in ("reached", "reached_uncertain")
    odo_metrics = compute_metrics(
        [o.t - goal_t0 for o in odo],
        [(o.x, o.y, o.theta) for o in odo],
        mins,
        success=success,
        final_goal_distance=math.hypot(odo[-1].x - GOAL[0], odo[-1].y - GOAL[1]),
    )
    sim_text = sim_log.read_text(errors="replace")
    true = _moving(_true_path(sim_text))
    truth = odo_metrics
    if len(true) >= 2:  # ground truth from the emulator's TRUE_POSE log (as control.harness)
        truth = compute_metrics(
            [p[0] for p in true],
            [(x, y, th) for _, x, y, th in true],
            mins,
            success=success,
            final_goal_distance=math.hypot(true[-1][1] - GOAL[0], true[-1][2] - GOAL[1]),
        )
    _report(truth, odo_metrics, outcome, rec, true, out, goal_t0, seed)
    return 0 if success else 1


def _enqueue(
    inbox: queue.SimpleQueue[tuple[str, bytes]], key: str
) -> Callable[[zenoh.Sample], None]:
    def cb(sample: zenoh.Sample) -> None:  # Zenoh thread: enqueue only
        inbox.put((key, sample.payload.to_bytes()))

    return cb


def _drive(
    ep: str, scale: float, timeout: float, safety: tuple[int, ...]
) -> tuple[Recording, int, str]:
    rec = Recording()
    inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
    with zenoh.open(client_config([ep])) as session:
        subs = [
            session.declare_subscriber(f"{PREFIX}/{k}", _enqueue(inbox, k))
            for k in ("odom", "sonar", "nav", "status")
        ]
        try:
            end = time.monotonic() + 30.0
            while rec.status is None or rec.status.link != "connected" or not rec.odom:
                if time.monotonic() > end:
                    print("daemon did not connect to the emulator", file=sys.stderr)
                    return rec, 1, ""
                with contextlib.suppress(queue.Empty):
                    _record(rec, *inbox.get(timeout=0.2), safety)
            st = rec.status
            robot = st.robot.subclass if st.robot else "?"
            print(
                f"robot {robot} connected, battery {st.battery_v or 0:.1f} V; "
                f"sending goal ({GOAL[0]:g}, {GOAL[1]:g}) over Zenoh"
            )
            rec.odom.clear()
            rec.sonar_min.clear()
            reply = submit_goal(session, PREFIX, *GOAL, None)
            if reply is None or not reply.accepted or reply.id is None:
                print(f"goal not accepted: {reply}", file=sys.stderr)
                return rec, 1, ""
            print(f"goal {reply.id} accepted")
            follower = Follower(reply.id, sys.stdout)
            end = time.monotonic() + timeout / scale + 30.0
            while time.monotonic() < end:
                try:
                    key, raw = inbox.get(timeout=0.5)
                except queue.Empty:
                    continue
                _record(rec, key, raw, safety)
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
            for s in subs:
                s.undeclare()


def _report(
    metrics: object,
    odo_metrics: object,
    outcome: str,
    rec: Recording,
    true: list[tuple[float, ...]],
    out: Path,
    goal_t0: float,
    seed: int,
) -> None:
    from control.harness import Episode, Trace
    from control.plots import format_table_i, plot_energy, plot_path, plot_states
    from sim_firmware.world import load_world

    m = metrics.as_dict()  # type: ignore[attr-defined]
    o = odo_metrics.as_dict()  # type: ignore[attr-defined]
    table = format_table_i(m)
    odo_line = (
        f"as the daemon's odometry saw it: distance {o['distance']:.2f} m, time {o['time']:.2f} s,"
        f" average speed {1000 * o['avg_speed']:.0f} mm/s, smoothness {o['smoothness']:.2f} deg"
    )
    print()
    print(
        "Table I (ours: emulator ground-truth path + sonar over Zenoh; paper: Freire et al. 2004)"
    )
    print(table)
    print(odo_line)
    st = rec.status
    if st is not None:
        print(
            f"loop {st.loop.rate_hz:.1f} Hz (target {st.loop.target_hz:g}), "
            f"{st.loop.overruns} overruns, {st.loop.late_sips} late SIPs, "
            f"{st.errors.link_losses} link losses"
        )
    world = load_world("office")
    nav = [n for n in rec.nav if n.controllers]
    diag = [
        DiagView(
            n.system_energy or 0.0,
            n.phase_change,
            {c.name: CtrlState(c.active) for c in n.controllers},
        )
        for n in nav
    ]
    t_true = [p[0] - true[0][0] for p in true] if true else []
    path_tr = Trace(
        t=t_true,
        true_pose=[(x, y, th) for _, x, y, th in true],
        odom_pose=[(o.x, o.y, o.theta) for o in rec.odom],
    )
    diag_tr = Trace(t=[n.t - goal_t0 for n in nav], diag=list(diag))
    ep_path = Episode(metrics, path_tr, "office", seed)  # type: ignore[arg-type]
    ep_diag = Episode(metrics, diag_tr, "office", seed)  # type: ignore[arg-type]
    files = []
    if true:
        plot_path(world, ep_path, str(out / "fig10_path.png"))
        files.append("fig10_path.png")
    if diag:
        plot_energy(ep_diag, str(out / "fig8_energy.png"))
        plot_states(ep_diag, str(out / "fig9_states.png"))
        files += ["fig8_energy.png", "fig9_states.png"]
    (out / "table_i.txt").write_text(f"{table}\n{odo_line}\noutcome: {outcome}\n")
    print(f"outcome: {outcome}; wrote {', '.join([*files, 'table_i.txt'])} to {out}/")
