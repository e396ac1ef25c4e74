"""A digest of what the navigators command, to compare two builds of the same source.

    python -m bench.step_digest

SHA-256 over the exact bytes of every command (u, w) and pose estimate of two seeded office
episodes (fused and planned, ray sonar, noise on, 60 s) and of the fused step on the
``bench.control_duty`` sweeps (with its pose covariance). Equal digests: the builds steer the
robot identically, bit for bit. ``bench.compiled`` compares the pure and the compiled build.
"""

from __future__ import annotations

import hashlib
import struct

from control.navigator import FusedNavigator, NavigatorConfig
from control.planned import PlannedNavigator
from protocol import params_for
from sim_firmware.lab.harness import run_episode
from sim_firmware.world import load_world

from .control_duty import GOAL, sweeps


def digest() -> str:
    h = hashlib.sha256()
    world = load_world("office")
    sonars = params_for("p2dx").sonars
    for nav in (FusedNavigator(sonar_poses=sonars), PlannedNavigator(sonar_poses=sonars)):
        ep = run_episode(
            world, nav, seed=3, noise=True, max_time=60.0, sonar_model="ray",
            record_diagnostics=False,
        )  # fmt: skip
        tr = ep.trace
        for u, w, est in zip(tr.u, tr.w, tr.est_pose, strict=True):
            h.update(struct.pack("<5d", u, w, *est))
    fused = FusedNavigator(NavigatorConfig(), sonar_poses=params_for("p3dx-sh").sonars)
    for ranges, pose in sweeps(200):
        u, w, d = fused.step(ranges, pose, GOAL, 0.1)
        h.update(struct.pack("<5d", u, w, *d.pose))
        if d.pose_cov is not None:
            h.update(struct.pack("<9d", *(v for row in d.pose_cov for v in row)))
    return h.hexdigest()


def main() -> int:
    print(digest())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
