"""bench/table1 end to end on the smallest subset: every figure is in the JSON and agrees
with the runs it summarises."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from bench.table1 import main


def test_one_world_per_family_and_model_to_json(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "t1.json"
    main(["--seeds", "0", "--suite", "1", "--families", "clutter", "--models", "cone,ray",
          "--navs", "fused,paper", "--no-baselines", "--jobs", "1", "--max-time", "15",
          "--json", str(out)])  # fmt: skip
    text = capsys.readouterr().out
    assert "clutter  ray      paper" in text and "held out" not in text
    data = json.loads(out.read_text())
    runs = data["suites"]["runs"]
    assert len(runs) == 2 * 2  # models x navigators, one world
    assert {r["part"] for r in runs} == {"development"}
    for r in runs:
        assert r["outcome"] in ("reached", "reached_uncertain", "timeout")
        assert r["success"] == (r["true_distance"] <= 0.25)
        assert r["shortest_path"] > 0 and r["est_error"] >= 0 and r["odom_error"] >= 0
    for s in data["suites"]["summary"]:
        sel = [
            r
            for r in runs
            if r["model"] == s["model"]
            and r["nav"] == s["nav"]
            and s["family"] in ("all", r["family"])
        ]
        assert s["runs"] == len(sel)
        assert s["success"] == pytest.approx(sum(r["success"] for r in sel) / len(sel))
        reached = [r for r in sel if r["outcome"] == "reached"]
        assert s["reached"] == len(reached)
        if reached:
            assert s["reached_precision"] == pytest.approx(
                sum(r["success"] for r in reached) / len(reached)
            )
        else:
            assert s["reached_precision"] is None  # no claim, no precision (not 0, not 100)


def _one_suite_run(tmp_path: Path, odometry: str, navs: str) -> list[dict]:
    """One classic world, cone, 15 s, on ``odometry``: the runs of ``navs`` from the JSON."""
    out = tmp_path / f"{odometry}.json"
    main(["--seeds", "0", "--suite", "1", "--families", "classic", "--models", "cone",
          "--navs", navs, "--no-baselines", "--jobs", "1",
          "--max-time", "15", "--odometry", odometry, "--json", str(out)])  # fmt: skip
    data = json.loads(out.read_text())
    assert data["suites"]["odometry"] == odometry
    runs: list[dict] = data["suites"]["runs"]
    return runs


def test_perfect_odometry_leaves_the_raw_navigators_on_the_true_pose(tmp_path: Path) -> None:
    """``--odometry perfect``: the suites' odometry is the true motion, so a navigator with
    every correction off (``-raw``) ends on the true pose; realistic odometry does not."""
    runs = {
        odo: _one_suite_run(tmp_path, odo, "fused-raw,planned-raw")
        for odo in ("perfect", "realistic")
    }
    assert {r["nav"] for r in runs["perfect"]} == {"fused-raw", "planned-raw"}
    for r in runs["perfect"]:
        assert r["odom_error"] < 1e-9 and r["est_error"] < 1e-6
    for r in runs["realistic"]:
        assert r["odom_error"] > 1e-3 and r["est_error"] == pytest.approx(r["odom_error"])


def test_heading_perfect_odometry_keeps_only_the_distance_errors(tmp_path: Path) -> None:
    """``--odometry heading-perfect``: the end heading of raw odometry is the true one, its
    position is not (the wheel-scale error stays); ``no-rotation`` keeps the drift."""
    for odo, heading_exact in (("heading-perfect", True), ("no-rotation", False)):
        (r,) = _one_suite_run(tmp_path, odo, "fused-raw")
        assert r["odom_error"] > 1e-3
        assert (r["odom_heading_error"] < 1e-9) is heading_exact


def _calibrated_run(tmp_path: Path, how: str) -> dict[str, Any]:
    """One 5 s classic-world run of robot 0 (cone, fused) with ``--calibrate how``: its row."""
    out = tmp_path / f"{how}.json"
    main(["--seeds", "0", "--suite", "1", "--families", "classic", "--models", "cone",
          "--navs", "fused", "--no-baselines", "--jobs", "1", "--max-time", "5",
          "--calibrate", how, "--json", str(out)])  # fmt: skip
    data = json.loads(out.read_text())
    assert data["suites"]["calibrate"] == how
    (r,) = data["suites"]["runs"]
    row: dict[str, Any] = r
    return row


def test_calibrated_to_the_truth_gets_the_emulators_own_factor(tmp_path: Path) -> None:
    """``--calibrate truth`` hands the navigators the emulated robot's own rotation factor (a
    perfect calibration); ``--calibrate`` (a spin) measures it within 0.4 %."""
    from bench.table1 import ODOMETRY, _world
    from sim_firmware.lab.harness import true_rotation_factor

    true = true_rotation_factor(_world("classic", 0), seed=0, odometry=ODOMETRY["realistic"])
    assert abs(true - 1.0) > 1e-3  # a wheelbase error to calibrate
    for how in ("truth", "spin"):
        r = _calibrated_run(tmp_path, how)
        assert r["rotation_factor"] == pytest.approx(true, abs=0 if how == "truth" else 0.004)


def test_the_office_robots_are_calibrated_as_the_suites_are(tmp_path: Path) -> None:
    """``--calibrate`` applies to the office world's runs too: seed 0's robot gets its own
    factor there (``truth``: the emulator's, in the office)."""
    from bench.table1 import ODOMETRY
    from sim_firmware.lab.harness import true_rotation_factor
    from sim_firmware.world import load_world

    out = tmp_path / "office.json"
    main(["--seeds", "1", "--suite", "0", "--office-models", "cone", "--max-time", "5",
          "--calibrate", "truth", "--json", str(out)])  # fmt: skip
    (r,) = json.loads(out.read_text())["office"]["cone"]["runs"]
    true = true_rotation_factor(load_world("office"), seed=0, odometry=ODOMETRY["realistic"])
    assert r["rotation_factor"] == true and abs(true - 1.0) > 1e-3


def test_a_warm_up_goal_teaches_the_robot_its_odometry_errors(tmp_path: Path) -> None:
    """``--calibrate learned``: what the robot of run 0 learns on one goal in another classic
    world (``learned_calibration``) is within a third of each uncalibrated error of its true
    one, and within three of its own sds (an honest claim)."""
    import math

    from bench.table1 import ODOMETRY, WARMUP_WORLD, _world, learned_calibration
    from sim_firmware.lab.harness import _sim_robot

    cal = learned_calibration("cone", 17, 0, "realistic", 120.0)
    world = _world("classic", 17 * 1000 + WARMUP_WORLD)
    true = _sim_robot(world, 0, True, "p2dx", "cone", ODOMETRY["realistic"]).odometry
    for got, truth, none, sd in (
        (cal.rotation_factor, true.rotation_factor, 1.0, cal.rot_sigma),
        (cal.drift_rate, true.drift_per_m, 0.0, cal.drift_sigma),
        (cal.distance_factor, true.distance_factor, 1.0, cal.scale_sigma),
    ):
        assert abs(got - truth) <= abs(none - truth) / 3.0, (got, truth)
        assert abs(got - truth) <= 3.0 * sd, (got, truth, sd)
    assert abs(true.drift_per_m) > math.radians(0.1)  # errors worth learning
    for how in ("learned", "spin-learned"):  # the turns spun first, then the warm-up
        r = _calibrated_run(tmp_path, how)
        if how == "spin-learned":  # 5 s of warm-up learn little: the spin's factor stays
            assert r["rotation_factor"] == pytest.approx(true.rotation_factor, abs=0.004)
