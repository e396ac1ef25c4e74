"""`pioneer-teleop`: drive the robot from the keyboard of a terminal.

    w / up arrow      forward          a / left arrow    turn left
    s / down arrow    backward         d / right arrow   turn right
    space             stop (ends a goal, the robot holds)
    e                 e-stop (latched)  c                 clear the e-stop
    q                 quit (sends a stop)

The daemon's teleop dead-man stops the robot 0.5 s after the last ``<p>/cmd/vel``. A terminal
sends no key-up event, only the key again while it is held (auto-repeat, after an initial delay
of 0.25-0.6 s). So a key counts as held until ``--hold`` seconds (0.6) pass without it; while it
is held the command is repeated at ``--rate`` (10 Hz, well inside the dead-man), and when it is
released one zero velocity is sent at once. Ctrl-C quits like q.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import select
import sys
import termios
import time
import tty
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import zenoh

from .client_auth import add_client_flags, client_setup
from .messages import Status
from .version import add_version_flag

KEYMAP = {
    "w": "forward",
    "up": "forward",
    "s": "backward",
    "down": "backward",
    "a": "left",
    "left": "left",
    "d": "right",
    "right": "right",
    " ": "stop",
    "e": "estop",
    "c": "clear",
    "q": "quit",
    "\x03": "quit",  # Ctrl-C in raw mode
}
ARROWS = {"A": "up", "B": "down", "C": "right", "D": "left"}


def keys(data: bytes) -> Iterator[str]:
    """Key names in a chunk read from the terminal: letters (lower-cased), space, arrows (CSI
    ``ESC [ A`` or SS3 ``ESC O A``); anything else is skipped."""
    text = data.decode("latin-1")
    i = 0
    while i < len(text):
        ch = text[i]
        if ch == "\x1b" and i + 2 < len(text) and text[i + 1] in "[O":
            name = ARROWS.get(text[i + 2])
            i += 3
            if name:
                yield name
            continue
        i += 1
        yield ch.lower() if ch.isalpha() else ch


@dataclass
class Drive:
    """The command state: what to send on every tick (pure; times in wall seconds)."""

    speed: float = 0.2  # m/s
    turn: float = 0.5  # rad/s
    hold: float = 0.6  # s a key counts as held after its last repeat
    v: float = 0.0
    w: float = 0.0
    last_key: float = -1e9
    moving: bool = False

    def press(self, action: str, now: float) -> None:
        v, w = {
            "forward": (self.speed, 0.0),
            "backward": (-self.speed, 0.0),
            "left": (0.0, self.turn),
            "right": (0.0, -self.turn),
        }[action]
        self.v, self.w, self.last_key, self.moving = v, w, now, True

    def halt(self) -> None:
        self.v = self.w = 0.0
        self.moving = False

    def tick(self, now: float) -> tuple[float, float] | None:
        """The velocity to send now: the held command, one zero on release, else nothing."""
        if not self.moving:
            return None
        if now - self.last_key <= self.hold:
            return self.v, self.w
        self.halt()
        return 0.0, 0.0


class Teleop:
    def __init__(self, session: zenoh.Session, prefix: str, drive: Drive) -> None:
        self.session, self.prefix, self.drive = session, prefix, drive
        self.status: Status | None = None
        self.drove = False  # sent a velocity: quitting then sends a stop
        self._sub = session.declare_subscriber(f"{prefix}/status", self._on_status)

    def _on_status(self, sample: zenoh.Sample) -> None:
        with contextlib.suppress(ValueError):
            self.status = Status.model_validate_json(sample.payload.to_bytes())

    def put(self, key: str, body: dict[str, object]) -> None:
        self.session.put(f"{self.prefix}/{key}", json.dumps(body))

    def act(self, action: str, now: float) -> bool:
        """Apply one key action; False to quit."""
        if action in ("forward", "backward", "left", "right"):
            self.drive.press(action, now)
            self.drove = True
        elif action == "stop":
            self.drive.halt()
            self.put("cmd/stop", {})
        elif action == "estop":
            self.drive.halt()
            self.put("cmd/estop", {"action": "engage"})
        elif action == "clear":
            self.put("cmd/estop", {"action": "clear"})
        elif action == "quit":
            return False
        return True

    def line(self) -> str:
        st = self.status
        mode = f"{st.mode:<10} e-stop {'ENGAGED' if st.estop else 'clear  '}" if st else "no status"
        d = self.drive
        held = "held" if d.moving else "    "
        return f"\rv {d.v:+.2f} m/s  w {d.w:+.2f} rad/s  {held}  daemon: {mode}  "

    def close(self) -> None:
        self._sub.undeclare()


def run(tel: Teleop, fd: int, rate: float, out: object = sys.stdout) -> int:
    period = 1.0 / rate
    next_tick = time.monotonic()
    shown = ""
    try:
        while True:
            timeout = max(0.0, next_tick - time.monotonic())
            if select.select([fd], [], [], timeout)[0]:
                data = os.read(fd, 64)
                if not data:
                    break
                now = time.monotonic()
                for k in keys(data):
                    action = KEYMAP.get(k)
                    if action is not None and not tel.act(action, now):
                        return 0
            now = time.monotonic()
            if now >= next_tick:
                cmd = tel.drive.tick(now)
                if cmd is not None:
                    tel.put("cmd/vel", {"v": cmd[0], "w": cmd[1]})
                if (line := tel.line()) != shown:
                    shown = line
                    sys.stdout.write(line)
                    sys.stdout.flush()
                next_tick = max(next_tick + period, now)
    except KeyboardInterrupt:
        pass
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="pioneer-teleop",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--speed", type=float, default=0.2, help="linear speed (m/s)")
    ap.add_argument("--turn", type=float, default=0.5, help="turn rate (rad/s)")
    ap.add_argument("--hold", type=float, default=0.6, help="key counts as held for (s)")
    ap.add_argument("--rate", type=float, default=10.0, help="command repeat rate (Hz)")
    add_client_flags(ap)
    add_version_flag(ap)
    args = ap.parse_args(argv)
    if not sys.stdin.isatty():
        ap.error("needs a terminal on standard input")
    prefix, conf = client_setup(ap, args)
    fd = sys.stdin.fileno()
    with zenoh.open(conf) as session:
        tel = Teleop(session, prefix, Drive(args.speed, args.turn, args.hold))
        saved = termios.tcgetattr(fd)
        print(
            f"pioneer-teleop {prefix}: w/a/s/d or arrows drive (hold), space stop, e e-stop, "
            "c clear, q quit",
            flush=True,
        )
        try:
            tty.setcbreak(fd)
            return run(tel, fd, args.rate)
        finally:
            termios.tcsetattr(fd, termios.TCSADRAIN, saved)
            if tel.drove:
                tel.put("cmd/stop", {})  # leave the robot stopped
            tel.close()
            print(flush=True)


if __name__ == "__main__":
    sys.exit(main())
