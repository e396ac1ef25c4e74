"""Starting and stopping the processes of a bench run (emulator, linetap, daemon, helper
modules) in one temporary directory, with their logs."""

from __future__ import annotations

import contextlib
import json
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from sim_firmware.launch import PY, Launched, emulator_argv, launch

ROOT = Path(__file__).resolve().parent.parent


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


Proc = Launched  # the lab's one launcher (sim_firmware/launch.py)


class Fleet:
    """Owns every subprocess a bench starts; stops them all (newest first) on exit."""

    def __init__(self, workdir: Path | None = None, nice: int = 0) -> None:
        self.nice = nice  # niceness of every process started (negative needs CAP_SYS_NICE)
        self.tmp = tempfile.TemporaryDirectory(prefix="pioneer-bench-")
        self.dir = workdir or Path(self.tmp.name)
        self.procs: list[Proc] = []

    def __enter__(self) -> Fleet:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        for p in reversed(self.procs):
            with contextlib.suppress(Exception):
                p.stop()
        self.procs.clear()
        self.tmp.cleanup()

    def spawn(self, name: str, argv: Sequence[str], env: dict[str, str] | None = None) -> Proc:
        proc = launch(name, argv, self.dir / f"{name}.log", env=env, cwd=ROOT, nice=self.nice)
        self.procs.append(proc)
        return proc

    def emulator(
        self,
        name: str = "sim",
        *,
        world: str = "office",
        seed: int = 1,
        time_scale: float = 1.0,
        baud: int | None = None,
        link: Path | None = None,
        extra: Sequence[str] = (),
        timeout: float = 30.0,
    ) -> tuple[Proc, str]:
        """Start `python -m sim_firmware --pty`; return it and the pty path it printed."""
        argv = emulator_argv(
            world=world,
            link=link,
            seed=seed,
            time_scale=time_scale,
            baud=baud,
            extra=["--log-level", "WARNING", *extra],
        )
        proc = self.spawn(name, argv)
        line = proc.ready(timeout, prefix="PTY ")
        if line is None:
            raise RuntimeError(f"{name} did not print 'PTY <path>':\n{proc.tail()}")
        return proc, line.split(None, 1)[1].strip()

    def daemon(
        self,
        name: str,
        port: str,
        *,
        listen: Sequence[str],
        connect: Sequence[str] = (),
        rate: float = 10.0,
        switch_baud: int = 0,
        baud: int = 9600,
        env: dict[str, str] | None = None,
    ) -> Proc:
        """Start `python -m bridge run` with a TOML config written for it."""
        toml = "\n".join(
            [
                "[robot]",
                f"name = {json.dumps(name)}",
                f"port = {json.dumps(port)}",
                f"baud = {baud}",
                f"switch_baud = {switch_baud}",
                "[loop]",
                f"rate = {rate}",
                "[zenoh]",
                f"listen = {json.dumps(list(listen))}",
                f"connect = {json.dumps(list(connect))}",
                "[log]",
                'level = "WARNING"',
                "",
            ]
        )
        cfg = self.dir / f"bridge-{name}.toml"
        cfg.write_text(toml)
        argv = [PY, "-m", "bridge", "run", "--config", str(cfg)]
        return self.spawn(f"bridge-{name}", argv, env=env)

    def linetap(
        self,
        name: str,
        robot_pty: str,
        link: Path,
        log: Path,
        timeout: float = 30.0,
        *,
        tcp: bool = False,
    ) -> tuple[Proc, str]:
        """Start the team's timestamping relay (`sim_firmware.linetap`, no faults) in front of
        the emulator; returns it and the host-side port to give the daemon: a pty path, or with
        ``tcp`` a loopback ``socket://`` URL (the relay as a TCP server, like MobileSim's)."""
        if tcp:
            args = ["--robot", robot_pty, "--tcp", "127.0.0.1:0", "--log", str(log)]
            proc, line = self.module(name, "sim_firmware.linetap", args, "TCP ", timeout)
            return proc, "socket://" + line.split(None, 1)[1].strip()
        args = ["--robot", robot_pty, "--pty", "--link", str(link), "--log", str(log)]
        proc, line = self.module(name, "sim_firmware.linetap", args, "PTY ", timeout)
        return proc, line.split(None, 1)[1].strip()

    def module(
        self, name: str, module: str, args: Sequence[str], ready_prefix: str, timeout: float = 30.0
    ) -> tuple[Proc, str]:
        """Start `python -m <module> <args>`; wait for a stdout line starting with ready_prefix."""
        proc = self.spawn(name, [PY, "-m", module, *args])
        line = proc.ready(timeout, prefix=ready_prefix)
        if line is None:
            raise RuntimeError(f"{name} not ready ({ready_prefix!r}):\n{proc.tail()}")
        return proc, line


def wait_for(pred: Callable[[], bool], timeout: float, interval: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(interval)
    return pred()
