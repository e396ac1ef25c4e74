"""Driving by hand against a real daemon on the emulator: pioneer-teleop through a real pty,
pioneer-goal --cancel and Ctrl-C, pioneer-estop."""

from __future__ import annotations

import os
import pty
import select
import signal
import subprocess
import time

import pytest

from bridge.teleop import Drive, keys
from sim_firmware.launch import PY

from .conftest import Robot


def test_keys_decodes_letters_and_arrows() -> None:
    assert list(keys(b"wA \x1b[A\x1b[D\x1bOB\x1b[Zq")) == ["w", "a", " ", "up", "left", "down", "q"]


def test_drive_repeats_while_held_and_zeroes_once_on_release() -> None:
    d = Drive(speed=0.2, turn=0.5, hold=0.6)
    assert d.tick(0.0) is None  # nothing pressed: nothing sent (no fight with a goal)
    d.press("forward", 1.0)
    assert d.tick(1.1) == (0.2, 0.0)
    assert d.tick(1.5) == (0.2, 0.0)  # still within hold of the last key
    d.press("forward", 1.6)
    assert d.tick(2.1) == (0.2, 0.0)
    assert d.tick(2.3) == (0.0, 0.0)  # released: one zero ...
    assert d.tick(2.4) is None  # ... then silence (the daemon's dead-man ends teleop)


class PtyProc:
    def __init__(self, argv: list[str]) -> None:
        self.master, slave = pty.openpty()
        self.p = subprocess.Popen(
            argv, stdin=slave, stdout=slave, stderr=slave, start_new_session=True
        )
        os.close(slave)
        self.out = b""

    def read_until(self, text: bytes, timeout: float) -> None:
        end = time.monotonic() + timeout
        while text not in self.out:
            left = end - time.monotonic()
            assert left > 0, f"{text!r} not seen; output {self.out[-2000:]!r}"
            if select.select([self.master], [], [], min(left, 0.1))[0]:
                try:
                    self.out += os.read(self.master, 4096)
                except OSError:
                    break

    def drain(self) -> None:
        while select.select([self.master], [], [], 0)[0]:
            try:
                self.out += os.read(self.master, 4096)
            except OSError:
                return

    def write(self, data: bytes) -> None:
        os.write(self.master, data)

    def close(self) -> int:
        if self.p.poll() is None:
            self.p.kill()
        rc = self.p.wait(5)
        os.close(self.master)
        return rc


def _hold(tp: PtyProc, key: bytes, seconds: float, robot: Robot, every: float = 0.04) -> list:
    """Auto-repeat ``key`` for ``seconds`` as a held key does; odom samples seen meanwhile."""
    w = robot.w
    w.pump()
    n0 = len(w.history["odom"])
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        tp.write(key)
        tp.drain()
        time.sleep(every)  # the key repeat itself: this is the stimulus, not a synchronisation
    w.pump()
    return list(w.history["odom"][n0:])


def test_teleop_through_a_pty(robot: Robot) -> None:
    robot.idle()
    w = robot.w
    tp = PtyProc([PY, "-m", "bridge.teleop", *robot.client_args(), "--rate", "20"])
    try:
        tp.read_until(b"space stop", 20)
        tp.read_until(b"daemon: stopped", 10)  # it sees the daemon's status
        held = _hold(tp, b"w", 2.0, robot)
        assert w.status.mode == "teleop"
        # the command is repeated while held: 2 s of wall time = 4 simulated s, 8 dead-man
        # periods; the robot keeps moving at the commanded speed for the whole last second
        late = [o for o in held if o.t >= held[-1].t - 2.0]
        assert late and min(o.v for o in late) > 0.15, [round(o.v, 3) for o in late]
        t_release = time.monotonic()
        w.wait_for(lambda w: abs(w.odom.v) < 0.01, 5, "robot stops once the key is released")
        assert time.monotonic() - t_release < 0.6 + 1.5  # hold + deceleration
        turning = _hold(tp, b"\x1b[D", 1.5, robot)  # left arrow
        assert max(o.w for o in turning) > 0.3
        w.wait_for(lambda w: abs(w.odom.w) < 0.02, 5, "turn stops on release")
        tp.write(b"e")
        w.wait_for(lambda w: w.status.estop and w.status.mode == "estop", 5, "e-stop engaged")
        tp.read_until(b"ENGAGED", 5)
        tp.write(b"c")
        w.wait_for(lambda w: not w.status.estop, 5, "e-stop cleared")
        tp.write(b"q")
        assert tp.p.wait(5) == 0
        w.wait_for(lambda w: w.status.mode == "stopped", 5, "quit leaves the robot stopped")
    finally:
        tp.close()
    robot.idle()


# pioneer-goal as a user starts it from a terminal: SIGINT handled (a test run started in the
# background, e.g. `make test &`, inherits SIGINT ignored, and Python keeps it ignored)
_AS_FROM_A_TERMINAL = (
    "import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "sys.argv[0] = 'pioneer-goal'; runpy.run_module('bridge.goal_cli', run_name='__main__')"
)


def _start_goal(robot: Robot, x: float, y: float) -> subprocess.Popen[str]:
    p = subprocess.Popen(
        [PY, "-c", _AS_FROM_A_TERMINAL, str(x), str(y), *robot.client_args()],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert p.stdout is not None
    line = p.stdout.readline()
    assert "accepted" in line, line + p.stderr.read() if p.stderr else line
    return p


def test_ctrl_c_on_pioneer_goal_cancels_it(robot: Robot) -> None:
    robot.idle()
    w = robot.w
    p = _start_goal(robot, 3.0, 0.0)
    try:
        w.wait_for(lambda w: w.nav.state == "navigating" and w.odom.v > 0.05, 10, "goal running")
        gid = w.nav.goal.id  # type: ignore[union-attr]
        p.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        w.wait_for(
            lambda w: w.nav.state == "idle" and w.nav.last_result.id == gid,  # type: ignore[union-attr]
            1.0,
            "daemon idle within 1 s of Ctrl-C",
        )
        assert time.monotonic() - t0 < 1.0
        assert w.nav.last_result is not None and w.nav.last_result.outcome == "cancelled"
        out, err = p.communicate(timeout=5)
        assert p.returncode == 130
        assert f"interrupted: goal {gid} cancelled" in out
        assert "Traceback" not in err and "KeyboardInterrupt" not in err
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    robot.idle()


def test_ctrl_c_while_the_goal_is_being_accepted_is_held_until_its_id_is_known() -> None:
    """The daemon may accept a goal and drive before its reply reaches pioneer-goal: a Ctrl-C
    then must not kill the tool before it knows which goal to cancel (seen once under load:
    the robot drove on). Inside the submission the signal is noted, then acted on."""
    from bridge.goal_cli import _sigint_deferred

    before = signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal
    try:
        with _sigint_deferred() as hit:
            signal.raise_signal(signal.SIGINT)  # no KeyboardInterrupt here
            assert hit == [True]
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGINT)  # outside: Ctrl-C as usual
    finally:
        signal.signal(signal.SIGINT, before)


def test_goal_cancel_command(robot: Robot) -> None:
    robot.idle()
    w = robot.w
    r0 = subprocess.run(
        [PY, "-m", "bridge.goal_cli", "--cancel", *robot.client_args()],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r0.returncode == 0 and "no goal running" in r0.stdout
    reply = w.goal(3.0, 0.0)
    assert reply.accepted
    w.wait_for(lambda w: w.nav.state == "navigating", 10, "goal running")
    r = subprocess.run(
        [PY, "-m", "bridge.goal_cli", "--cancel", *robot.client_args()],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 0, r.stderr
    assert f"goal {reply.id} cancelled" in r.stdout
    w.wait_for(lambda w: w.nav.state == "idle", 2, "idle after --cancel")
    robot.idle()


def test_estop_command(robot: Robot) -> None:
    robot.idle()
    w = robot.w
    for action, want in (("engage", True), ("clear", False)):
        r = subprocess.run(
            [PY, "-m", "bridge.estop_cli", action, *robot.client_args()],
            capture_output=True,
            text=True,
            timeout=30,
        )
        assert r.returncode == 0, r.stderr
        assert ("engaged" if want else "cleared") in r.stdout
        w.wait_for(lambda w, want=want: w.status.estop is want, 2, f"e-stop {action}")
