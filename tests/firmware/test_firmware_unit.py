"""Firmware in process (sans-I/O): commands, watchdog, schedules, packets. Simulated time only."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from protocol import (
    ConfigPacket,
    EncoderPacket,
    Packet,
    SimStat,
    Sip,
    StreamDecoder,
    SyncReply,
    encode_command,
    encode_sim_set_pose,
    params_for,
    vel2_arg,
)
from sim_firmware.firmware import Firmware
from sim_firmware.pacing import UartPacer
from sim_firmware.robot import SimRobot
from sim_firmware.world import load_world

from .conftest import wall_world


class Bench:
    """A Firmware plus a host that speaks raw commands; time advances in 10 ms ticks."""

    def __init__(self, world: str = "empty", name: str = "pioneer-sim", **kw: Any) -> None:
        self.params = params_for("p3dx-sh")
        self.robot = SimRobot(load_world(world), self.params, seed=3, noise=False)
        self.fw = Firmware(
            self.robot, self.params, SyncReply(name, "Pioneer", "p3dx-sh"), pose_log_period=0, **kw
        )
        self.dec = StreamDecoder()
        self.t = 0.0
        self.packets: list[tuple[float, Packet]] = []

    def send(self, *cmds: bytes) -> None:
        for c in cmds:
            self.fw.receive_data(c, self.t)

    def run(self, seconds: float, pulse: float | None = 0.5) -> None:
        last = self.t
        for _ in range(round(seconds / 0.01)):
            self.t = round(self.t + 0.01, 6)
            if pulse is not None and self.t - last >= pulse:
                self.send(encode_command(0))
                last = self.t
            self.fw.advance(self.t)
            self.packets.extend((self.t, p) for p in self.dec.feed(self.fw.data_to_send()))

    def open(self, enable: bool = True) -> None:
        self.send(*(encode_command(i) for i in range(3)), encode_command(1, 1))
        if enable:
            self.send(encode_command(4, 1))
        self.run(0.01)

    def sips(self) -> list[Sip]:
        return [Sip.decode(p) for _, p in self.packets if p.id in (0x32, 0x33)]

    def last_sip(self) -> Sip:
        return self.sips()[-1]


def test_motors_disabled_until_enable() -> None:
    b = Bench()
    b.open(enable=False)
    b.send(encode_command(11, 300))
    b.run(1.0)
    assert b.robot.true_pose[0] == 0.0 and b.last_sip().flags & 1 == 0
    assert b.fw.stats.motion_ignored == 1
    b.send(encode_command(4, 1), encode_command(11, 300))
    b.run(1.0)
    assert b.robot.true_pose[0] > 0.1 and b.last_sip().flags & 1


def test_vel_distance_and_sip_type() -> None:
    b = Bench()
    b.open()
    b.send(encode_command(11, 400))
    b.run(3.0)
    # 0.3 m/s^2 ramp (MS default TransAccel 300): 4/3 s ramping, then steady
    ramp = 0.4 / 0.3
    want = 0.5 * 0.4 * ramp + 0.4 * (3.0 - ramp)
    assert b.robot.true_pose[0] == pytest.approx(want, abs=0.02)
    s = b.last_sip()
    assert s.packet_id == 0x33 and s.left_vel == s.right_vel == 400  # ARCOS: moving
    assert abs(s.x - round(b.fw.odometry()[0] * 1000)) <= 5  # one 10 ms physics step


def test_watchdog_stops_then_resumes_setpoints() -> None:
    b = Bench()
    b.open()
    b.send(encode_command(11, 300))
    b.run(2.0)
    b.run(3.0, pulse=None)  # silence: stops after 2 s (§2.4)
    assert b.fw.stats.watchdog_trips == 1
    assert b.robot.v == 0.0 and b.last_sip().left_vel == 0
    b.send(encode_command(0))  # any packet: resume the last setpoint
    b.run(2.0)
    assert b.robot.v == pytest.approx(0.3)


def test_watchdog_zero_only_disables() -> None:
    b = Bench(watchdog=0.0)
    b.open()
    b.send(encode_command(11, 300))
    b.run(4.0, pulse=None)
    assert b.fw.stats.watchdog_trips == 0 and b.robot.v == pytest.approx(0.3)


def test_estop_latched_until_stopped() -> None:
    b = Bench()
    b.open()
    b.send(encode_command(11, 500))
    b.run(2.0)
    b.send(encode_command(55, 1), encode_command(11, 500))  # VEL right after ESTOP is ignored
    b.run(0.02)
    assert b.robot.v == 0.0
    b.run(1.0)
    assert b.robot.v == 0.0 and b.fw.stats.motion_ignored == 1
    b.send(encode_command(11, 200))  # stopped: motion accepted again
    b.run(1.0)
    assert b.robot.v == pytest.approx(0.2)


def test_move_and_head() -> None:
    b = Bench()
    b.open()
    b.send(encode_command(8, 500))  # MOVE 500 mm
    b.run(6.0)
    assert b.robot.true_pose[0] == pytest.approx(0.5, abs=0.01) and b.robot.v == 0.0
    b.send(encode_command(12, 90))  # HEAD 90 deg (odometry frame)
    b.run(5.0)
    assert math.degrees(b.robot.true_pose[2]) == pytest.approx(90.0, abs=1.0)
    b.send(encode_command(13, -45))  # DHEAD -45
    b.run(4.0)
    assert math.degrees(b.robot.true_pose[2]) == pytest.approx(45.0, abs=1.0)
    assert b.last_sip().control == pytest.approx(45 / 360 * 4096, abs=8)  # setpoint


def test_vel2_rotvel_and_stop() -> None:
    b = Bench()
    b.open()
    b.send(encode_command(32, vel2_arg(-100, 100)))  # turn in place, ccw
    b.run(2.0)
    w = 0.2 / b.params.wheel_base
    assert b.robot.w == pytest.approx(w, rel=0.02) and abs(b.robot.v) < 1e-9
    s = b.last_sip()
    assert s.rot_vel == pytest.approx(math.degrees(w) * 10, abs=1)
    assert s.right_vel == pytest.approx(100, abs=1) and s.left_vel == pytest.approx(-100, abs=1)
    b.send(encode_command(29))
    b.run(2.0)
    assert b.robot.w == 0.0 and b.last_sip().flags & 1  # STOP keeps motors enabled


def test_setv_seta_limits_and_config_reply() -> None:
    b = Bench()
    b.open()
    b.send(encode_command(6, 250), encode_command(5, 1000), encode_command(11, 800))
    b.run(0.5)
    assert b.robot.v == pytest.approx(0.25)  # SETV caps VEL; SETA 1000 reached it in 0.25 s
    b.send(encode_command(18))  # CONFIG without argument
    b.run(0.2)
    cfg = ConfigPacket.decode(next(p for _, p in b.packets if p.id == 0x20))
    got = (cfg.watchdog, cfg.sip_cycle, cfg.trans_vel_max, cfg.trans_accel)
    assert got == (2000, 100, 250, 1000)
    assert cfg.reset_baud == 2 and cfg.name == "pioneer-sim" and cfg.subtype == "p3dx-sh"


def test_encoder_packets_follow_sips() -> None:
    b = Bench()
    b.open()
    b.send(encode_command(19, 2), encode_command(11, 200))
    b.run(1.0)
    ids = [p.id for _, p in b.packets]
    i = ids.index(0x90)
    assert ids[i - 1] in (0x32, 0x33)
    enc = [EncoderPacket.decode(p) for _, p in b.packets if p.id == 0x90]
    assert len(enc) >= 9 and enc[-1].left > enc[0].left > 0
    b.send(encode_command(19, 0))
    n = len(enc)
    b.run(0.5)
    assert sum(1 for _, p in b.packets if p.id == 0x90) == n


def test_sim_stat_and_set_pose() -> None:
    b = Bench(name="MobileSim")
    b.open()
    b.send(encode_sim_set_pose(1000, -2000, 90), encode_command(237, 1))
    b.run(0.3)
    stats = [SimStat.decode(p) for _, p in b.packets if p.id == 0x62]
    assert len(stats) == 1 and (stats[0].x, stats[0].y, stats[0].th) == (1000, -2000, 90)
    assert b.fw.odometry() == (0.0, 0.0, 0.0)  # odometry unchanged (§7.2)


def test_seto_resets_odometry() -> None:
    b = Bench()
    b.open()
    b.send(encode_command(11, 300))
    b.run(1.5)
    assert b.last_sip().x > 100
    b.send(encode_command(29))
    b.run(1.5)
    b.send(bytes.fromhex("fafb04073b073b"))  # p2os SETO "07 3B" (§9.1 #4)
    b.run(0.2)
    assert abs(b.last_sip().x) < 15


def test_unknown_and_ignored_commands_counted() -> None:
    b = Bench()
    b.open()
    b.send(encode_command(200, 5), encode_command(14), encode_command(201), encode_command(92, 0))
    b.run(0.2)
    assert b.fw.stats.unknown_commands == 3 and b.fw.stats.unknown_ids[200] == 1
    assert b.fw.stats.ignored_commands == 1  # SOUNDTOG: known, not modelled


def test_sonar_off_and_firmware_schedule(tmp_path: Path) -> None:
    b = Bench(world=wall_world(tmp_path), sonar_schedule="firmware")
    b.open()
    b.run(2.0)
    counts = [len(s.sonar) for s in b.sips()[1:]]
    assert min(counts) >= 2 and max(counts) <= 6  # about 2.5 firings x 2 banks per SIP
    seen = {r.number for s in b.sips() for r in s.sonar}
    assert seen == set(range(16))
    front = [r.range for s in b.sips() for r in s.sonar if r.number in (3, 4)]
    assert all(abs(r - 1836) < 30 for r in front)
    b.send(encode_command(28, 0))
    b.run(0.5)
    assert b.last_sip().sonar == () and b.last_sip().flags & 0x1E == 0


def test_collision_sets_stall_and_bumpers(tmp_path: Path) -> None:
    b = Bench(world=wall_world(tmp_path, 1.0))
    b.open()
    b.send(encode_command(11, 300))
    b.run(5.0)
    s = b.last_sip()
    assert s.stall_bumpers & 0x0101 == 0x0101 and s.stall_bumpers & 0xFE00  # front bumper
    assert b.robot.true_pose[0] == pytest.approx(1.0 - 0.25, abs=0.02)


def test_close_restores_defaults_and_stops() -> None:
    b = Bench()
    b.open()
    b.send(encode_command(6, 100), encode_command(11, 300))
    b.run(1.0)
    b.send(encode_command(2, 1))
    n = len(b.sips())
    b.run(1.0)
    assert len(b.sips()) == n and b.robot.v == 0.0
    b.open()
    assert b.fw.motion.limits.max_vel == pytest.approx(2.2)


def test_uart_pacer_rate() -> None:
    p = UartPacer(9600)
    p.push(b"x" * 96, 0.0)
    assert p.pop(0.05) == b"x" * 48  # 960 bytes/s
    assert len(p.pop(0.1)) == 48 and p.pending() == 0
    assert UartPacer(None).pop(0.0) == b""


def test_hostbaud_switches_rate_and_close_restores() -> None:
    b = Bench()
    b.open()
    b.send(encode_command(50, 2))
    assert b.fw.host_baud == 38400 and b.fw.stats.host_baud == 38400
    b.send(encode_command(2, 1))
    assert b.fw.host_baud == 9600


def test_uart_pacer_drops_on_overrun_and_bursts() -> None:
    p = UartPacer(2400)  # 240 bytes/s, 0.5 s backlog = 120 bytes
    p.push(b"a" * 100, 0.0)
    p.push(b"b" * 100, 0.0)  # would need 0.83 s of line time: dropped whole
    assert p.pending() == 100 and p.dropped == 100
    nxt = p.next_release()
    assert nxt == pytest.approx(10 / 2400)  # one byte time (> the 4 ms burst granularity)
    assert p.pop(0.25) == b"a" * 60


def test_battest_overrides_battery() -> None:
    b = Bench()
    b.open()
    b.send(encode_command(250, 105))
    b.run(0.2)
    assert b.last_sip().battery == 105 and b.last_sip().battery_x10 == 105
    b.send(encode_command(250, 0))
    b.run(0.2)
    assert b.last_sip().battery == 130


def test_p2dx_conversion_factors_and_15_bit_wrap(tmp_path: Path) -> None:
    p = params_for("p2dx")  # DistConv 0.84 mm/unit, RangeConv 0.268 mm/unit (§6.1)
    robot = SimRobot(load_world(wall_world(tmp_path, 2.0)), p, seed=1, noise=False)
    fw = Firmware(robot, p, SyncReply("pioneer-sim", "Pioneer", "p2dx"), pose_log_period=0)
    dec = StreamDecoder()
    for c in (*(encode_command(i) for i in range(3)), encode_command(1, 1)):
        fw.receive_data(c, 0.0)
    fw.advance(0.2)
    sip = [Sip.decode(q) for q in dec.feed(fw.data_to_send()) if q.id in (0x32, 0x33)][-1]
    r3 = next(r.range for r in sip.sonar if r.number == 3)
    assert r3 * 0.268 == pytest.approx((2000 - 166) / math.cos(math.radians(2.5)), abs=2)
    robot.reset_odometry((-0.0084, 0.0, 0.0))  # -10 units: the counter wraps to 32758
    fw.advance(0.4)
    sip = [Sip.decode(q) for q in dec.feed(fw.data_to_send()) if q.id in (0x32, 0x33)][-1]
    assert sip.x == 32768 - 10
