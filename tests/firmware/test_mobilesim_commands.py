"""MobileSim's simulator commands (§7.2) and command-line conventions on our emulator: SIM_EXIT
exits with the client's code (or is ignored on request), SIM_RESET, SIMSTAT with the odometry
error block, `--start` in map units, and no command number of any shape stops the SIPs."""

from __future__ import annotations

import math
import random
from collections.abc import Callable
from pathlib import Path

import pytest

from protocol import (
    Command,
    Packet,
    SimStat,
    StreamDecoder,
    SyncReply,
    encode_command,
    frame,
    params_for,
)
from sim_firmware.firmware import Firmware
from sim_firmware.laser import SimLaser
from sim_firmware.robot import SimRobot
from sim_firmware.world import load_world

from .conftest import TIMEOUT, Link, SimProcess, wait_for
from .test_laser import HANDSHAKE

P = params_for("p3dx-sh")


def open_firmware(noise: bool = False) -> Firmware:
    robot = SimRobot(load_world("office"), P, seed=3, noise=noise)
    fw = Firmware(
        robot, P, SyncReply("MobileSim", "Pioneer", "p3dx-sh"), transport="tcp",
        laser=SimLaser(), honour_sim_exit=True,
    )  # fmt: skip
    for b in HANDSHAKE:
        fw.receive_data(b, 0.0)
    fw.advance(0.2)
    fw.data_to_send()
    return fw


def packets(fw: Firmware) -> list[Packet]:
    return StreamDecoder().feed(fw.data_to_send())


def test_every_command_number_and_shape_is_survived_and_counted() -> None:
    fw = open_firmware()
    rng = random.Random(14)
    t = 0.2
    shapes = [b"", b"\x3b\x01\x00", b"\x1b\xff\x7f", b"\x2b\x03abc", b"\x2b", b"\x3b\x01"]
    for cmd in range(256):
        if cmd in (Command.CLOSE, Command.SIM_EXIT):
            continue  # these end the session / the process (tested below)
        for body in [*shapes, bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40)))]:
            fw.receive_data(frame(bytes((cmd,)) + body), t)
        t += 0.01
        fw.advance(t)
        fw.receive_data(encode_command(Command.PULSE), t)
    fw.advance(t + 0.5)
    assert fw.exit_requested is None
    assert any(p.id == 0x32 for p in packets(fw))  # still serving SIPs
    s = fw.stats
    assert s.unknown_commands > 0 and sum(s.unknown_ids.values()) == s.unknown_commands


def test_sim_reset_and_simstat_with_odometry_error() -> None:
    fw = open_firmware(noise=True)
    fw.receive_data(encode_command(Command.ENABLE, 1), 0.2)
    fw.receive_data(encode_command(Command.VEL, 300), 0.2)
    fw.advance(2.2)
    x0, y0, _ = fw.robot.world.start
    assert math.hypot(fw.robot.true_pose[0] - x0, fw.robot.true_pose[1] - y0) > 0.3
    fw.receive_data(encode_command(Command.SIM_STAT, 1), 2.2)
    fw.advance(2.4)
    (st,) = [SimStat.decode(p) for p in packets(fw) if p.id == 0x62]
    odo = fw.robot.odometry
    assert st.flags & 0x04  # odometry-error information present
    assert st.odom_err_x == round((odo.distance_factor - 1.0) * 1e7) != 0
    assert st.odom_err_th == round((odo.rotation_factor - 1.0) * 1e7) != 0
    assert st.x == pytest.approx(fw.robot.true_pose[0] * 1000, abs=40)  # one cycle earlier
    fw.receive_data(encode_command(Command.SIM_RESET), 2.4)
    fw.advance(2.5)
    assert fw.robot.true_pose[:2] == pytest.approx((x0, y0), abs=0.02)
    assert fw.odometry()[:2] == pytest.approx((0.0, 0.0), abs=0.02)


def test_sim_exit_sets_the_exit_code() -> None:
    fw = open_firmware()
    fw.receive_data(encode_command(Command.SIM_EXIT, 3), 0.3)
    assert fw.exit_requested == 3


@pytest.mark.parametrize(("policy", "code"), [("honour", 7), ("ignore", None)])
def test_cli_sim_exit(
    sim_factory: Callable[..., SimProcess], policy: str, code: int | None
) -> None:
    sim = sim_factory("--world", "empty", "--tcp", "127.0.0.1:0", "--sim-exit", policy)
    link = Link(sim.where, tcp=True)
    try:
        for b in HANDSHAKE:
            link.write(b)
        link.expect(0x32)
        link.write(encode_command(Command.SIM_EXIT, 7))
        if code is None:
            for _ in range(3):
                link.expect(0x32)  # still there
            assert sim.proc.poll() is None
        else:
            assert sim.proc.wait(timeout=TIMEOUT) == code
    finally:
        link.close()


@pytest.mark.parametrize(("kind", "start"), [("map", "1000,-500,90"), ("json", "1,-0.5,90")])
def test_cli_start_pose_in_the_world_units(
    sim_factory: Callable[..., SimProcess], tmp_path: Path, kind: str, start: str
) -> None:
    if kind == "map":
        mp = tmp_path / "box.map"
        mp.write_text('2D-Map\nCairn: RobotHome 0 0 0 "" ICON "h"\nLINES\n-5000 5000 5000 5000\n')
        world = ["-m", str(mp), "-p", "0"]  # MobileSim flags: TCP without --tcp
    else:
        world = ["--world", "empty", "--tcp", "127.0.0.1:0"]
    sim = sim_factory(*world, "--start", start, "--noise", "off")
    assert sim.ready.startswith("TCP 127.0.0.1:")
    link = Link(sim.where, tcp=True)
    try:
        for b in HANDSHAKE:
            link.write(b)
        link.expect(0x32)
        link.write(encode_command(Command.SIM_STAT, 1))
        st = SimStat.decode(link.expect(0x62))
    finally:
        link.close()
    assert (st.x, st.y, st.th) == (1000, -500, 90)  # mm, mm, deg: the map's units
    wait_for(lambda: "at (1.000, -0.500, 90.0 deg)" in sim.stderr())


def test_laser_packets_follow_the_sip_and_never_exceed_200_bytes() -> None:
    fw = open_firmware()
    for b in (
        encode_command(Command.SIM_LRF_SET_RES, 50),  # 0.5 deg: 361 readings
        encode_command(Command.SIM_LRF_ENABLE, 1),  # plain 0x60 packets
    ):
        fw.receive_data(b, 0.25)
    fw.advance(0.45)
    ids = [(p.id, len(p.to_bytes())) for p in packets(fw)]
    assert ids[0][0] == 0x32
    laser = [n for i, n in ids if i == 0x60]
    assert len(laser) == 2 * 12  # two cycles of ceil(361 / 32) packets
    assert max(laser) <= 200
