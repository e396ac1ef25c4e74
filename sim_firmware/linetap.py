"""Line tap: a fault-injecting relay between the emulated robot and the daemon.

    robot side (emulator pty or TCP)  <->  linetap  <->  host side (new pty + stable link, or TCP)

Every byte is relayed in both directions. The relay is frame-aware (docs/protocol.md §1.1, §1.2): it
splits each direction into packets (FA FB N body CK) and raw bytes, so faults can be applied to a
seeded fraction of packets — drop, duplicate, delay, truncate, checksum corruption, a flipped
bit, a garbage burst before the packet — and the host side can be "unplugged" for N seconds (the
pty master is closed, the link removed, then a new pty is created and linked at the same path; in
TCP mode the listener and connection are closed and reopened on the same port). If the robot side
goes away (emulator restarted) the tap reopens it by path/address and carries on.

The pieces are shared: framing and faults per direction are sim_firmware/linefaults.py
``FaultyDirection`` (the same seeded draws as the in-process ``faulty://`` pyserial handler), the
host side is the emulator's own pty / TCP endpoint (sim_firmware/transport.py ``PtyEndpoint`` /
``TcpEndpoint``), the robot side is opened by transport.py ``connect_client``. linetap adds the
relay process around them: output queues, reconnection, the control socket, the log.

Faults are changed at run time through a unix control socket (one JSON object per line, one JSON
reply per line; see `TapControl`), e.g.
    {"cmd": "set", "dir": "both", "faults": {"checksum": 0.1, "garbage": 0.05}}
    {"cmd": "unplug", "seconds": 3.0}   {"cmd": "plug"}   {"cmd": "stats"}   {"cmd": "clear"}
    {"cmd": "robot", "connected": false}    (drop the robot side until told otherwise)

With `--log FILE` every packet is logged, one CSV line per packet:
    dir,t_first,t_last,t_out,id,length,action
`dir` is r2h (robot->host) or h2r; `t_first`/`t_last` are time.monotonic() (CLOCK_MONOTONIC,
comparable across processes on one machine) when the packet's first and last byte were read by the
tap, `t_out` when it was written on. For latency work: the last byte of a robot->host packet is
`t_last` of r2h lines; the first byte of a host->robot packet is `t_first` of h2r lines.

CLI (prints `PTY <path>` or `TCP <host>:<port>`, then `CTL <socket>`, flushed, when ready):
    python -m sim_firmware.linetap --robot PATH|tcp://HOST:PORT (--pty [--link PATH] |
        --tcp HOST:PORT) [--control SOCK] [--seed N] [--log FILE] [--faults JSON]
"""

from __future__ import annotations

import argparse
import contextlib
import heapq
import json
import logging
import os
import random
import selectors
import signal
import socket
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Literal, TextIO

from .linefaults import Chunk, DirStats, Faults, FaultyDirection, Framer, Out
from .transport import PtyEndpoint, TcpEndpoint, connect_client

__all__ = ["Chunk", "DirStats", "Faults", "Framer", "LineTap", "TapConfig", "TapControl"]

log = logging.getLogger("sim_firmware.linetap")

Direction = Literal["r2h", "h2r"]
DIRECTIONS: tuple[Direction, Direction] = ("r2h", "h2r")
MAX_PENDING = 8192  # output queued for a reader that does not drain; beyond it the queue is dropped
RECONNECT_S = 0.05  # robot-side reopen period


class Endpoint:
    """One side of the relay: an fd we read from and write to, with an output queue (what a slow
    reader has not taken yet, up to MAX_PENDING). The fd belongs to whoever attached it: the
    host side's to transport.PtyEndpoint / TcpEndpoint (the emulator's pty and TCP transport),
    the robot side's to the tap; ``detach`` calls the owner's close."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.fd: int | None = None
        self._close: Callable[[], None] | None = None
        self.out = bytearray()

    @property
    def connected(self) -> bool:
        return self.fd is not None

    def attach(self, fd: int, close: Callable[[], None]) -> None:
        self.fd = fd
        self._close = close
        self.out.clear()

    def detach(self) -> None:
        if self._close is not None:
            with contextlib.suppress(OSError):
                self._close()
        self.fd = None
        self._close = None
        self.out.clear()

    def read(self) -> bytes | None:
        """Bytes available, b"" if none, None if the peer is gone."""
        assert self.fd is not None
        try:
            data = os.read(self.fd, 4096)
        except BlockingIOError:
            return b""
        except OSError:
            return None
        return data if data else None

    def flush(self) -> bool:
        """Write what is queued; False if the peer is gone."""
        if self.fd is None or not self.out:
            return True
        try:
            n = os.write(self.fd, self.out)
        except BlockingIOError:
            return True
        except OSError:
            return False
        del self.out[:n]
        return True


def _keep_open() -> None:
    """The host pty's fds stay with its PtyEndpoint (closed on unplug), not with the relay."""


@dataclass
class TapConfig:
    robot: str  # emulator pty path or tcp://host:port
    host_pty: bool = True
    link: str | None = None  # stable symlink for the host pty
    host_tcp: tuple[str, int] | None = None  # listen address instead of a pty
    control: str | None = None  # unix control socket path
    seed: int = 0
    log_path: str | None = None
    faults: dict[str, Faults] = field(default_factory=lambda: {d: Faults() for d in DIRECTIONS})


class LineTap:
    """The relay: a single-threaded selector loop. `run()` until `stop()` or a signal."""

    def __init__(self, cfg: TapConfig) -> None:
        self.cfg = cfg
        self.rng = random.Random(cfg.seed)
        # framer, faults and counters of each direction (sim_firmware/linefaults.py, as faulty://)
        self.lines = {d: FaultyDirection(cfg.faults[d], self.rng) for d in DIRECTIONS}
        self.counters = {"unplugs": 0, "robot_reconnects": 0, "host_connections": 0}
        self.robot = Endpoint("robot")
        self.host = Endpoint("host")
        self.sel = selectors.DefaultSelector()
        self._timers: list[tuple[float, int, Callable[[], None]]] = []
        self._seq = 0
        self._running = False
        # the host side: the emulator's own pty / TCP endpoint (sim_firmware/transport.py; the
        # pty's slave is held open there, so the master never sees EIO)
        self._host_pty: PtyEndpoint | None = None
        self._host_tcp: TcpEndpoint | None = None
        if cfg.host_tcp is not None:
            self._host_tcp = TcpEndpoint(*cfg.host_tcp)  # its port is kept across unplugs
        else:
            self._host_pty = PtyEndpoint(cfg.link)
        self._unplugged_until: float | None = None
        self._robot_wanted = True
        self._next_robot_try = 0.0
        self._ctl_sock: socket.socket | None = None
        self._ctl_clients: dict[int, tuple[socket.socket, bytearray]] = {}
        self._log: TextIO | None = (
            open(cfg.log_path, "w", buffering=1)  # noqa: SIM115 - closed in close()
            if cfg.log_path
            else None
        )
        if self._log:
            self._log.write("dir,t_first,t_last,t_out,id,length,action\n")

    @property
    def faults(self) -> dict[Direction, Faults]:
        """Each direction's faults (to replace them, set ``lines[d].faults``)."""
        return {d: ln.faults for d, ln in self.lines.items()}

    @property
    def stats(self) -> dict[Direction, DirStats]:
        return {d: ln.stats for d, ln in self.lines.items()}

    # --- host side -------------------------------------------------------------------------
    def host_address(self) -> str:
        """`PTY <path>` or `TCP host:port` (what the daemon should open)."""
        if self._host_tcp is not None:
            return f"TCP {self._host_tcp.host}:{self._host_tcp.port}"
        assert self._host_pty is not None
        return f"PTY {self.cfg.link or self._host_pty.path}"

    def _plug_host(self) -> None:
        self._unplugged_until = None
        if self._host_tcp is not None:
            self._host_tcp.open()
            assert self._host_tcp.listener is not None
            self.sel.register(self._host_tcp.listener, selectors.EVENT_READ, self._accept_host)
            return
        assert self._host_pty is not None
        self._host_pty.open()
        assert self._host_pty.master is not None
        self.host.attach(self._host_pty.master, _keep_open)
        self.counters["host_connections"] += 1
        self.sel.register(self._host_pty.master, selectors.EVENT_READ, self._on_host_readable)
        log.info("host side: pty %s (link %s)", self._host_pty.path, self.cfg.link)

    def _accept_host(self) -> None:
        tcp = self._host_tcp
        assert tcp is not None
        if self.host.connected:  # one host at a time: the newest wins, like a re-plugged cable
            self._drop_host_conn()
        if not tcp.accept():
            return
        assert tcp.client is not None
        self.host.attach(tcp.client.fileno(), tcp.drop_client)
        self.counters["host_connections"] += 1
        self.lines["h2r"].reset()
        self.sel.register(tcp.client.fileno(), selectors.EVENT_READ, self._on_host_readable)

    def _drop_host_conn(self) -> None:
        if self.host.fd is not None:
            self.sel.unregister(self.host.fd)
        self.host.detach()

    def _close_host(self) -> None:
        """Pull the host side out: its connection, then the pty (and its link) or the listener."""
        self._drop_host_conn()
        if self._host_pty is not None:
            self._host_pty.close()
        if self._host_tcp is not None:
            if self._host_tcp.listener is not None:
                self.sel.unregister(self._host_tcp.listener)
            self._host_tcp.close()

    def unplug(self, seconds: float) -> None:
        """Pull the cable on the host side for `seconds` (then a new pty at the same link)."""
        if self._unplugged_until is not None:
            self._unplugged_until = max(self._unplugged_until, time.monotonic() + seconds)
            return
        self.counters["unplugs"] += 1
        log.info("unplug host side for %.2f s", seconds)
        self._close_host()
        self.lines["h2r"].reset()
        until = time.monotonic() + seconds
        self._unplugged_until = until
        self._at(until, self._maybe_replug)

    def plug(self) -> None:
        """End an unplug now (the cable goes back in early)."""
        if self._unplugged_until is not None:
            self._unplugged_until = time.monotonic()
            self._maybe_replug()

    def _maybe_replug(self) -> None:
        if self._unplugged_until is None:
            return
        if time.monotonic() + 1e-3 < self._unplugged_until:  # extended meanwhile
            self._at(self._unplugged_until, self._maybe_replug)
            return
        self._plug_host()
        log.info("host side plugged back: %s", self.host_address())

    # --- robot side ------------------------------------------------------------------------
    def _try_robot(self) -> None:
        if self.robot.connected or not self._robot_wanted:
            return
        target = self.cfg.robot
        try:
            self.robot.attach(*connect_client(target))
        except OSError:
            return
        assert self.robot.fd is not None
        self.sel.register(self.robot.fd, selectors.EVENT_READ, self._on_robot_readable)
        self.counters["robot_reconnects"] += 1
        self.lines["r2h"].reset()
        log.info("robot side connected: %s", target)

    def _drop_robot(self) -> None:
        if self.robot.fd is not None:
            self.sel.unregister(self.robot.fd)
            log.info("robot side lost: %s", self.cfg.robot)
        self.robot.detach()
        self.lines["r2h"].reset()

    def set_robot_connected(self, wanted: bool) -> None:
        self._robot_wanted = wanted
        if not wanted:
            self._drop_robot()

    # --- relaying --------------------------------------------------------------------------
    # A handler earlier in the same select() batch may have closed the other fd (e.g. a control
    # command dropped the robot side): every handler checks that its endpoint is still there.
    def _on_robot_readable(self) -> None:
        if not self.robot.connected:
            return
        data = self.robot.read()
        if data is None:
            self._drop_robot()
            return
        if data:
            self._relay("r2h", data)

    def _on_host_readable(self) -> None:
        if not self.host.connected:
            return
        data = self.host.read()
        if data is None:
            if self._host_tcp is not None:
                self._drop_host_conn()
            return
        if data:
            self._relay("h2r", data)

    def _relay(self, d: Direction, data: bytes) -> None:
        self._send(d, self.lines[d].feed(data, time.monotonic()))

    def _send(self, d: Direction, sent: list[tuple[Chunk, Out]]) -> None:
        for c, out in sent:
            if out.action == "drop":
                self._log_packet(d, c, None, "drop")
            elif out.action:
                self._emit(d, out.data, out.delay, c, out.action)
            else:
                self._emit(d, out.data, out.delay)

    def _emit(
        self, d: Direction, data: bytes, delay: float, c: Chunk | None = None, action: str = ""
    ) -> None:
        if delay > 0:
            self._at(time.monotonic() + delay, lambda: self._write(d, data, c, action))
        else:
            self._write(d, data, c, action)

    def _write(self, d: Direction, data: bytes, c: Chunk | None, action: str) -> None:
        ep = self.host if d == "r2h" else self.robot
        st = self.lines[d].stats
        if not ep.connected:
            st.lost_unplugged += len(data)
            if c is not None:
                self._log_packet(d, c, None, "lost")
            return
        if len(ep.out) + len(data) > MAX_PENDING:  # nobody reads (pty closed): drop stale bytes
            st.lost_overflow += len(ep.out)
            ep.out.clear()
        ep.out += data
        st.bytes_out += len(data)
        if not ep.flush():
            if ep is self.robot:
                self._drop_robot()
            elif self._host_tcp is not None:
                self._drop_host_conn()
        if c is not None:
            self._log_packet(d, c, time.monotonic(), action)

    def _log_packet(self, d: Direction, c: Chunk, t_out: float | None, action: str) -> None:
        if self._log is None:
            return
        pid = c.data[3] if len(c.data) > 3 else -1
        out = f"{t_out:.6f}" if t_out is not None else ""
        self._log.write(f"{d},{c.t_first:.6f},{c.t_last:.6f},{out},{pid},{len(c.data)},{action}\n")

    # --- control socket --------------------------------------------------------------------
    def _open_control(self) -> None:
        path = self.cfg.control
        if not path:
            return
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.bind(path)
        s.listen(4)
        s.setblocking(False)
        self._ctl_sock = s
        self.sel.register(s, selectors.EVENT_READ, self._accept_ctl)

    def _accept_ctl(self) -> None:
        assert self._ctl_sock is not None
        try:
            conn, _ = self._ctl_sock.accept()
        except BlockingIOError:
            return
        conn.setblocking(False)
        self._ctl_clients[conn.fileno()] = (conn, bytearray())
        fd = conn.fileno()
        self.sel.register(conn, selectors.EVENT_READ, lambda: self._on_ctl(fd))

    def _on_ctl(self, fd: int) -> None:
        if fd not in self._ctl_clients:
            return
        conn, buf = self._ctl_clients[fd]
        try:
            data = conn.recv(65536)
        except BlockingIOError:
            return
        except OSError:
            data = b""
        if not data:
            self.sel.unregister(conn)
            conn.close()
            del self._ctl_clients[fd]
            return
        buf += data
        while b"\n" in buf:
            line, _, rest = bytes(buf).partition(b"\n")
            buf[:] = rest
            reply = self.handle_command(line)
            with contextlib.suppress(OSError):
                conn.setblocking(True)
                conn.sendall(json.dumps(reply).encode() + b"\n")
                conn.setblocking(False)

    def handle_command(self, line: bytes | str) -> dict[str, Any]:
        """Apply one JSON control command; returns the reply object (never raises)."""
        try:
            msg = json.loads(line)
            if not isinstance(msg, dict):
                raise ValueError("command must be a JSON object")
            cmd = msg.get("cmd")
            if cmd == "set":
                dirs = _dirs(msg.get("dir", "both"))
                values = msg.get("faults", {})
                if not isinstance(values, dict):
                    raise ValueError("faults must be an object")
                for d in dirs:
                    trial = Faults(**asdict(self.faults[d]))
                    trial.update(values)  # validate before applying
                    self.lines[d].faults = trial
            elif cmd == "clear":
                for d in _dirs(msg.get("dir", "both")):
                    self.lines[d].faults = Faults()
            elif cmd == "unplug":
                seconds = float(msg.get("seconds", 1.0))
                if not 0 <= seconds < 3600:
                    raise ValueError("seconds must be in [0, 3600)")
                self.unplug(seconds)
            elif cmd == "plug":
                self.plug()
            elif cmd == "robot":
                self.set_robot_connected(bool(msg.get("connected", True)))
            elif cmd != "stats":
                raise ValueError(f"unknown cmd {cmd!r}")
            return {"ok": True, **self.snapshot()}
        except (ValueError, TypeError) as e:
            return {"ok": False, "error": str(e)}

    def snapshot(self) -> dict[str, Any]:
        return {
            "host": self.host_address() if self._unplugged_until is None else None,
            "host_connected": self.host.connected,
            "robot_connected": self.robot.connected,
            "unplugged": self._unplugged_until is not None,
            "counters": dict(self.counters),
            "stats": {d: asdict(s) for d, s in self.stats.items()},
            "faults": {d: asdict(f) for d, f in self.faults.items()},
        }

    # --- loop ------------------------------------------------------------------------------
    def _at(self, when: float, fn: Callable[[], None]) -> None:
        self._seq += 1
        heapq.heappush(self._timers, (when, self._seq, fn))

    def start(self) -> None:
        """Open the host side and the control socket (before printing readiness)."""
        self._plug_host()
        self._open_control()
        self._try_robot()

    def stop(self) -> None:
        self._running = False

    def run(self) -> None:
        self._running = True
        while self._running:
            now = time.monotonic()
            while self._timers and self._timers[0][0] <= now:
                _, _, fn = heapq.heappop(self._timers)
                fn()
            if not self.robot.connected and now >= self._next_robot_try:
                self._next_robot_try = now + RECONNECT_S
                self._try_robot()
            for d in DIRECTIONS:
                self._send(d, self.lines[d].flush_stale(now))
            for ep in (self.robot, self.host):
                if ep.out and not ep.flush():
                    if ep is self.robot:
                        self._drop_robot()
                    else:
                        self._drop_host_conn()
            timeout = 0.05
            if self._timers:
                timeout = min(timeout, max(0.0, self._timers[0][0] - time.monotonic()))
            if self.robot.out or self.host.out:
                timeout = min(timeout, 0.005)
            for key, _ in self.sel.select(timeout):
                try:
                    key.data()
                except OSError as e:  # one endpoint's trouble must not end the relay
                    log.warning("I/O error in %s: %s", getattr(key.data, "__name__", "?"), e)
        self.close()

    def close(self) -> None:
        self._drop_robot()
        self._close_host()  # idempotent (also when unplugged, or closed before)
        if self._ctl_sock is not None:
            self._ctl_sock.close()
            if self.cfg.control:
                with contextlib.suppress(OSError):
                    os.unlink(self.cfg.control)
        if self._log is not None:
            self._log.close()
            self._log = None


def _dirs(value: object) -> Sequence[Direction]:
    if value == "both":
        return DIRECTIONS
    if value in DIRECTIONS:
        return (value,)
    raise ValueError(f"dir must be 'r2h', 'h2r' or 'both', not {value!r}")


class TapControl:
    """Client for a running tap's control socket (used by tests and the soak bench)."""

    def __init__(self, path: str, timeout: float = 5.0) -> None:
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._sock.settimeout(timeout)
        self._sock.connect(path)
        self._rfile = self._sock.makefile("rb")

    def command(self, **msg: Any) -> dict[str, Any]:
        self._sock.sendall(json.dumps(msg).encode() + b"\n")
        line = self._rfile.readline()
        if not line:
            raise ConnectionError("linetap closed the control socket")
        reply: dict[str, Any] = json.loads(line)
        if not reply.get("ok"):
            raise ValueError(reply.get("error", "linetap error"))
        return reply

    def set(self, dir: str = "both", **faults: float) -> dict[str, Any]:
        return self.command(cmd="set", dir=dir, faults=faults)

    def clear(self, dir: str = "both") -> dict[str, Any]:
        return self.command(cmd="clear", dir=dir)

    def unplug(self, seconds: float) -> dict[str, Any]:
        return self.command(cmd="unplug", seconds=seconds)

    def plug(self) -> dict[str, Any]:
        return self.command(cmd="plug")

    def robot(self, connected: bool) -> dict[str, Any]:
        return self.command(cmd="robot", connected=connected)

    def stats(self) -> dict[str, Any]:
        return self.command(cmd="stats")

    def close(self) -> None:
        self._rfile.close()
        self._sock.close()

    def __enter__(self) -> TapControl:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def parse_faults(text: str | None) -> dict[str, Faults]:
    """`--faults` JSON: {"both"|"r2h"|"h2r": {...}} or a flat {...} for both directions."""
    out: dict[str, Faults] = {d: Faults() for d in DIRECTIONS}
    if not text:
        return out
    obj = json.loads(text)
    if not isinstance(obj, dict):
        raise ValueError("--faults must be a JSON object")
    if not any(k in obj for k in ("both", *DIRECTIONS)):
        obj = {"both": obj}
    for key, values in obj.items():
        for d in _dirs(key):
            out[d].update(values)
    return out


def _parse_hostport(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return host or "127.0.0.1", int(port)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m sim_firmware.linetap",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="fault keys (per packet probability 0..1, or seconds): "
        + ", ".join(f.name for f in fields(Faults)),
    )
    p.add_argument("--robot", required=True, help="emulator pty path or tcp://HOST:PORT")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--pty", action="store_true", help="offer a pty to the host (default)")
    g.add_argument("--tcp", metavar="HOST:PORT", help="offer a TCP listener to the host instead")
    p.add_argument("--link", help="stable symlink to the host pty (recreated on replug)")
    p.add_argument("--control", help="unix socket for run-time fault control")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--log", help="CSV log of every packet (see module doc)")
    p.add_argument("--faults", help='initial faults, JSON, e.g. \'{"r2h": {"checksum": 0.1}}\'')
    p.add_argument("-v", "--verbose", action="store_true")
    a = p.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if a.verbose else logging.INFO,
        stream=sys.stderr,
        format="%(asctime)s linetap %(levelname)s %(message)s",
    )
    try:
        faults = parse_faults(a.faults)
    except ValueError as e:
        p.error(str(e))
    cfg = TapConfig(
        robot=a.robot,
        host_pty=a.tcp is None,
        link=a.link,
        host_tcp=_parse_hostport(a.tcp) if a.tcp else None,
        control=a.control,
        seed=a.seed,
        log_path=a.log,
        faults=faults,
    )
    tap = LineTap(cfg)
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: tap.stop())
    tap.start()
    print(tap.host_address(), flush=True)
    if cfg.control:
        print(f"CTL {cfg.control}", flush=True)
    try:
        tap.run()
    finally:
        tap.close()
    return 0


def _iter_lines(path: str) -> Iterator[list[str]]:
    with open(path) as f:
        next(f, None)
        for line in f:
            yield line.rstrip("\n").split(",")


def read_log(path: str) -> list[dict[str, Any]]:
    """Parse a `--log` CSV into dicts (t_out None for dropped/lost packets)."""
    out: list[dict[str, Any]] = []
    for d, t0, t1, to, pid, n, action in _iter_lines(path):
        out.append(
            {
                "dir": d,
                "t_first": float(t0),
                "t_last": float(t1),
                "t_out": float(to) if to else None,
                "id": int(pid),
                "length": int(n),
                "action": action,
            }
        )
    return out


if __name__ == "__main__":
    with contextlib.suppress(KeyboardInterrupt):
        sys.exit(main())
