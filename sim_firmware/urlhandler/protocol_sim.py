"""``sim://<world>?...``: the emulator's firmware in this process, behind a pyserial port.

Query parameters (all optional): ``seed`` (1), ``time_scale`` (1), ``robot`` (p3dx-sh),
``noise`` (on), ``sonar_model`` (cone), ``sip_period`` (0.1), ``watchdog`` (2),
``identity`` (pioneer-sim; ``MobileSim`` gives the MobileSim layout), ``tcp`` (0; 1 = behave like
MobileSim's TCP port: closing the port ends the session), ``laser`` (0; 1 = a simulated LMS200
driven by MobileSim's laser commands, as ``pioneer-sim --laser``). ``<world>`` is a bundled
world name, a JSON file path or a MobileSim ``.map`` file.

A thread runs the firmware on its own ``ScaledClock`` (simulated seconds, ``time_scale`` times wall
time, like the emulator process) and writes its output into a pipe, so the port has a real
``fileno()`` that ``select()`` works on. ``write()`` hands bytes straight to the firmware.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import select
import termios
import threading
import time
import urllib.parse
from typing import Any

from serial.serialutil import PortNotOpenError, SerialBase, SerialException

from control.clock import ScaledClock
from protocol import SyncReply, params_for

from ..firmware import Firmware
from ..world import load_world

_MAX_WAIT = 0.05  # s wall: upper bound of one firmware-thread wait


def parse_sim_url(url: str) -> tuple[str, dict[str, str]]:
    parts = urllib.parse.urlsplit(url)
    if parts.scheme != "sim":
        raise SerialException(f"expected a sim:// URL, got {url!r}")
    world = (parts.netloc + parts.path) or "office"
    opts = {k: v[-1] for k, v in urllib.parse.parse_qs(parts.query).items()}
    known = {"seed", "time_scale", "robot", "noise", "sonar_model", "sip_period", "watchdog"}
    known |= {"identity", "tcp", "laser"}
    unknown = set(opts) - known
    if unknown:
        raise SerialException(f"sim://: unknown option(s) {', '.join(sorted(unknown))}")
    return world, opts


def _flag(opts: dict[str, str], key: str) -> bool:
    return opts.get(key, "0") not in ("0", "false", "")


def build_firmware(world_name: str, opts: dict[str, str], clock: ScaledClock) -> Firmware:
    from ..laser import seeded_laser
    from ..robot import SimRobot  # numpy-heavy

    world = load_world(world_name)
    params = params_for(opts.get("robot", "p3dx-sh"))
    tcp = _flag(opts, "tcp")
    seed, noise = int(opts.get("seed", "1")), opts.get("noise", "on") == "on"
    robot = SimRobot(
        world,
        params,
        seed=seed,
        noise=noise,
        sonar_model=opts.get("sonar_model", "cone"),
    )
    name = opts.get("identity", "MobileSim" if tcp else "pioneer-sim")
    return Firmware(
        robot,
        params,
        SyncReply(name, "Pioneer", params.name),
        sip_period=float(opts.get("sip_period", "0.1")),
        watchdog=float(opts.get("watchdog", "2")),
        transport="tcp" if tcp else "serial",
        autobaud=2,
        pose_log_period=0.0,
        start_time=clock.now(),
        laser=seeded_laser(seed, noise) if _flag(opts, "laser") else None,
    )


class Serial(SerialBase):
    """The firmware as a serial port. Baud rate changes are accepted (no pacing)."""

    is_open: bool
    firmware: Firmware
    clock: ScaledClock

    def open(self) -> None:
        if self._port is None:
            raise SerialException("port must be configured before it can be used")
        if self.is_open:
            raise SerialException("port already open")
        world, opts = parse_sim_url(str(self._port))
        try:
            self.clock = ScaledClock(float(opts.get("time_scale", "1")))
            self.firmware = build_firmware(world, opts, self.clock)
        except (ValueError, OSError) as e:
            raise SerialException(f"sim://: {e}") from e
        self._tcp = self.firmware.transport == "tcp"
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._r, self._w = os.pipe()
        os.set_blocking(self._r, False)
        os.set_blocking(self._w, False)
        self.dropped = 0  # output bytes nobody read (pipe full), like an unread serial line
        self._thread = threading.Thread(target=self._run, name=f"sim:{world}", daemon=True)
        self.is_open = True
        self._thread.start()

    def _reconfigure_port(self, *args: Any, **kwargs: Any) -> None:
        pass  # baud, parity, ... mean nothing in-process

    def close(self) -> None:
        if not self.is_open:
            return
        self.is_open = False
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=2.0)
        if self._tcp:
            with self._lock:
                self.firmware.link_lost(self.clock.now())
        for fd in (self._r, self._w):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._r = self._w = -1

    def fileno(self) -> int:
        if not self.is_open:
            raise PortNotOpenError()
        return self._r

    @property
    def in_waiting(self) -> int:
        if not self.is_open:
            raise PortNotOpenError()
        buf = bytearray(4)
        fcntl.ioctl(self._r, termios.FIONREAD, buf)
        return int.from_bytes(buf, "little")

    def read(self, size: int = 1) -> bytes:
        if not self.is_open:
            raise PortNotOpenError()
        end = None if self._timeout is None else time.monotonic() + self._timeout
        out = bytearray()
        while len(out) < size:
            try:
                chunk = os.read(self._r, size - len(out))
            except BlockingIOError:
                chunk = b""
            else:
                if not chunk:  # the firmware side closed (MobileSim mode, CLOSE): EOF
                    raise SerialException("sim://: the robot closed the connection")
            out += chunk
            if len(out) >= size or (chunk and self._timeout == 0):
                break
            wait = None if end is None else end - time.monotonic()
            if wait is not None and wait <= 0:
                break
            select.select([self._r], [], [], wait)
        return bytes(out)

    def write(self, data: bytes | bytearray | memoryview) -> int:
        if not self.is_open:
            raise PortNotOpenError()
        b = bytes(data)
        with self._lock:
            self.firmware.receive_data(b, self.clock.now())
        self._wake.set()
        return len(b)

    def reset_input_buffer(self) -> None:
        if not self.is_open:
            raise PortNotOpenError()
        with contextlib.suppress(BlockingIOError):
            while os.read(self._r, 65536):
                pass

    def reset_output_buffer(self) -> None:
        pass

    def flush(self) -> None:
        pass

    def _run(self) -> None:
        fw, clock = self.firmware, self.clock
        while not self._stop.is_set():
            with self._lock:
                now = clock.now()
                fw.advance(now)
                out = fw.data_to_send()
                close = fw.take_close_request()
                deadline = fw.next_deadline()
            if out:
                try:
                    os.write(self._w, out)
                except BlockingIOError:
                    self.dropped += len(out)
            if close and self._tcp:  # MobileSim closes the socket on CLOSE: the port hits EOF
                with self._lock:
                    os.close(self._w)
                    self._w = -1
                return
            self._wake.wait(min(_MAX_WAIT, clock.real_delay(deadline - clock.now())))
            self._wake.clear()


__all__ = ["Serial", "build_firmware", "parse_sim_url"]
