"""`pioneer-bridge calibrate`: spin the robot in place and measure its rotation factor.

The robot turns on the spot at ``--rate`` for ``--turns`` odometric turns while every SIP's
odometric heading and sonar ring are recorded; ``control.calibration`` finds the period with
which the ring repeats (docs/localization.md, "Calibrating the turns"). The result goes into the
config as ``nav.rotation_factor``. Run it where walls or furniture are within a few metres, with
room to turn (the robot does not translate), and with nothing moving nearby.

It opens the robot port itself (no daemon may hold it). The robot is stopped when the spin
ends, on every error, and on Ctrl-C; the firmware's own watchdog stops it if this process dies.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

from control.calibration import CalibrationError, SpinCalibration, spin_rotation_factor
from control.clock import ScaledClock
from protocol.session import LinkDown, Sensed

from .config import BridgeConfig
from .link import LinkSettings, RobotLink


@dataclass(frozen=True, slots=True)
class SpinRecording:
    headings: list[float]  # rad, odometric, unwrapped, one per SIP
    ranges: list[list[float]]  # m, the ring at each SIP


def record_spin(
    link: RobotLink,
    clock: ScaledClock,
    rate: float,
    turns: float,
    timeout: float,
    stop: threading.Event | None = None,
) -> SpinRecording:
    """Connect, spin at ``rate`` rad/s until odometry has turned ``turns`` times, stop.
    Raises CalibrationError if the link drops, the robot does not turn, or time runs out."""
    headings: list[float] = []
    ranges: list[list[float]] = []
    unwrapped, prev = 0.0, None
    target = turns * 2.0 * math.pi
    deadline = clock.now() + timeout
    try:
        while abs(unwrapped) < target:
            if stop is not None and stop.is_set():
                raise CalibrationError("interrupted")
            now = clock.now()
            if now > deadline:
                raise CalibrationError(
                    f"{math.degrees(abs(unwrapped)):.0f} deg of {math.degrees(target):.0f} "
                    f"turned in {timeout:g} s: motors off, e-stop, or the robot is blocked"
                    if link.connected
                    else f"no robot on {link.s.url} within {timeout:g} s"
                )
            for ev in link.service(now + 0.5, stop, return_on_sip=True):
                if isinstance(ev, LinkDown) and headings:
                    raise CalibrationError(f"link lost during the spin: {ev.reason}")
                if isinstance(ev, Sensed):
                    ring = link.session.ring
                    if ring is None:
                        raise CalibrationError("the robot reports no sonar ring")
                    th = ev.state.theta
                    if prev is not None:
                        unwrapped += math.remainder(th - prev, 2.0 * math.pi)
                    prev = th
                    headings.append(unwrapped)
                    ranges.append([float(r) for r in ring.ranges])
            if link.connected:
                link.session.drive(0.0, rate, True, clock.now())
                link.flush()
    finally:
        link.close("calibration done")
    return SpinRecording(headings, ranges)


def calibrate(
    cfg: BridgeConfig,
    rate: float = 0.5,
    turns: float = 2.2,
    timeout: float = 90.0,
    stop: threading.Event | None = None,
) -> SpinCalibration:
    """Spin the robot of ``cfg`` and return its rotation factor (CalibrationError if none)."""
    if not 0.1 <= abs(rate) <= 1.5:
        raise CalibrationError(f"rate {rate:g} rad/s: use 0.1 to 1.5")
    if not 1.5 <= turns <= 10.0:
        raise CalibrationError(f"{turns:g} turns: use 1.5 to 10")
    clock = ScaledClock(cfg.loop.time_scale)
    link = RobotLink(LinkSettings.from_config(cfg), clock)
    spin = record_spin(link, clock, rate, turns, timeout, stop)
    return spin_rotation_factor(spin.headings, spin.ranges)
