"""Control step hot vs at the daemon's duty cycle, side by side in one run.

    python -m bench.control_duty [--quick] [--steps N]

`bench_control` times `FusedNavigator.step` back to back (caches and branch predictors warm).
The daemon runs one step per cycle with other work (serial, Zenoh, JSON) in between, so each
step starts cold. Here the same navigator and the same office sonar sweeps are timed four ways:
back to back, one step every 20 ms (50 Hz) and one every 100 ms (10 Hz), sleeping in between, and
one step after reading a 16 MB buffer (the process evicts its own caches: a cold step that does
not depend on what the other processes on the machine do while this one sleeps, for A/B runs).
"""

from __future__ import annotations

import time

import numpy as np

from control.navigator import FusedNavigator, NavigatorConfig
from protocol import params_for
from sim_firmware.robot import SimRobot
from sim_firmware.world import load_world

from .figures import Figure, Stats, emit
from .machine import base_parser, print_header

GOAL = (5.0, 5.5)
TARGET_MEDIAN_US = 100.0
EVICT_BYTES = 16 << 20  # more than the L2 and L3 share of this process on the bench machine


def sweeps(n: int) -> list[tuple[list[float], tuple[float, float, float]]]:
    """Sonar sweeps and poses along a straight walk through the office world."""
    world = load_world("office")
    params = params_for("p3dx-sh")
    sim = SimRobot(world, params, seed=0, noise=True)
    x0, y0, th = world.start
    out = []
    for i in range(n):
        f = (i % 200) / 200.0
        pose = (x0 + 4.0 * f, y0 + 4.0 * f, th + 0.5 * f)
        sim.set_true_pose(*pose)
        out.append(([float(r) for r in sim.sonar_ranges()], pose))
    return out


def timed(nav: FusedNavigator, data: list[tuple[list[float], tuple[float, float, float]]],
          pause: float, evict: np.ndarray | None = None) -> list[float]:  # fmt: skip
    nav.reset()
    out: list[float] = []
    pc = time.perf_counter_ns
    for ranges, pose in data:
        if evict is not None:
            evict.sum()  # reads every line of the buffer
        t0 = pc()
        nav.step(ranges, pose, GOAL, 0.1)
        out.append((pc() - t0) / 1e3)
        if pause:
            time.sleep(pause)
    return out[5:]


def main(argv: list[str] | None = None) -> int:
    p = base_parser(__doc__)
    p.add_argument("--steps", type=int, default=None, help="steps per mode (default 300)")
    a = p.parse_args(argv)
    n = a.steps or (60 if a.quick else 300)
    print_header(f"control step: hot vs duty cycle, {n} steps each")
    nav = FusedNavigator(NavigatorConfig(), sonar_poses=params_for("p3dx-sh").sonars)
    data = sweeps(n)
    hot = Stats.of(timed(nav, data * 10, 0.0))
    res = {"hot": hot}
    for hz in (50, 10):
        res[f"{hz}hz"] = Stats.of(timed(nav, data, 1.0 / hz))
    evicted = Stats.of(timed(nav, data, 0.0, np.zeros(EVICT_BYTES, dtype=np.uint8)))
    emit(
        Figure(
            "control.step.hot",
            "control step back to back (like bench_control)",
            "us",
            hot,
            target=f"median <= {TARGET_MEDIAN_US:g} us",
            met=hot.median <= TARGET_MEDIAN_US,
        )
    )
    for hz in (50, 10):
        st = res[f"{hz}hz"]
        emit(
            Figure(
                f"control.step.{hz}hz",
                f"control step at the daemon's duty cycle, one per {1000 // hz} ms",
                "us",
                st,
                target=f"median <= {TARGET_MEDIAN_US:g} us",
                met=st.median <= TARGET_MEDIAN_US,
                note=f"{st.median / hot.median:.1f}x the hot median",
            )
        )
    emit(
        Figure(
            "control.step.evicted",
            f"control step after the process read {EVICT_BYTES >> 20} MB (caches evicted)",
            "us",
            evicted,
            note=f"{evicted.median / hot.median:.1f}x the hot median",
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
