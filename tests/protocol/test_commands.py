"""§8.2 command vectors, §1.3/§1.4 argument forms, VEL2 and SI helpers."""

from __future__ import annotations

import math

import pytest

from protocol import (
    ArgType,
    Command,
    Packet,
    commands_si,
    decode_command,
    decode_sim_set_pose,
    encode_command,
    encode_sim_set_pose,
    frame,
    params_for,
    split_two_bytes,
    split_vel2,
    two_bytes_arg,
    vel2_arg,
)

from .conftest import h

P3 = params_for("p3dx-sh")

VECTORS: list[tuple[str, bytes, str]] = [
    ("SYNC0", encode_command(Command.SYNC0), "FA FB 03 00 00 00"),
    ("PULSE", commands_si.pulse(), "FA FB 03 00 00 00"),
    ("SYNC1", encode_command(Command.SYNC1), "FA FB 03 01 00 01"),
    ("SYNC2", encode_command(Command.SYNC2), "FA FB 03 02 00 02"),
    ("OPEN int 1", commands_si.open_(), "FA FB 06 01 3B 01 00 02 3B"),
    ("CLOSE int 1", commands_si.close(), "FA FB 06 02 3B 01 00 03 3B"),
    ("ENABLE 1", commands_si.enable(True), "FA FB 06 04 3B 01 00 05 3B"),
    ("ENABLE 0", commands_si.enable(False), "FA FB 06 04 3B 00 00 04 3B"),
    ("VEL 300", commands_si.vel(0.3), "FA FB 06 0B 3B 2C 01 37 3C"),
    ("VEL -300", commands_si.vel(-0.3), "FA FB 06 0B 1B 2C 01 37 1C"),
    ("RVEL 20", commands_si.rvel(math.radians(20)), "FA FB 06 15 3B 14 00 29 3B"),
    ("RVEL -20", commands_si.rvel(math.radians(-20)), "FA FB 06 15 1B 14 00 29 1B"),
    ("MOVE -1000", commands_si.move(-1.0), "FA FB 06 08 1B E8 03 F0 1E"),
    ("HEAD 90", commands_si.head(math.pi / 2), "FA FB 06 0C 3B 5A 00 66 3B"),
    ("DHEAD -45", commands_si.dhead(math.radians(-45)), "FA FB 06 0D 1B 2D 00 3A 1B"),
    ("SETV 500", commands_si.setv(0.5), "FA FB 06 06 3B F4 01 FA 3C"),
    ("SETA -400", commands_si.seta(-0.4), "FA FB 06 05 1B 90 01 95 1C"),
    ("SETRV 100", commands_si.setrv(math.radians(100)), "FA FB 06 0A 3B 64 00 6E 3B"),
    ("SETRA 50", commands_si.setra(math.radians(50)), "FA FB 06 17 3B 32 00 49 3B"),
    ("SETO", commands_si.seto(), "FA FB 03 07 00 07"),
    ("CONFIG int 1", commands_si.config(), "FA FB 06 12 3B 01 00 13 3B"),
    ("CONFIG", encode_command(Command.CONFIG), "FA FB 03 12 00 12"),
    ("ENCODER 2", commands_si.encoder(2), "FA FB 06 13 3B 02 00 15 3B"),
    ("SONAR 1", commands_si.sonar(True), "FA FB 06 1C 3B 01 00 1D 3B"),
    ("STOP", commands_si.stop(), "FA FB 03 1D 00 1D"),
    ("ESTOP int 1", commands_si.estop(), "FA FB 06 37 3B 01 00 38 3B"),
    ("HOSTBAUD 2", encode_command(Command.HOSTBAUD, 2), "FA FB 06 32 3B 02 00 34 3B"),
    ("SOUNDTOG 0", encode_command(Command.SOUNDTOG, 0), "FA FB 06 5C 3B 00 00 5C 3B"),
    ("GRIPPER 1", encode_command(Command.GRIPPER, 1), "FA FB 06 21 3B 01 00 22 3B"),
    ("IOREQUEST 2", encode_command(Command.IOREQUEST, 2), "FA FB 06 28 3B 02 00 2A 3B"),
    ("BUMPSTALL 3", commands_si.bumpstall(3), "FA FB 06 2C 3B 03 00 2F 3B"),
    ("JOYDRIVE 1", encode_command(Command.JOYDRIVE, 1), "FA FB 06 2F 3B 01 00 30 3B"),
    ("VEL2 +100/-100", commands_si.vel2(0.1, -0.1, P3), "FA FB 06 20 3B FB 05 1B 40"),
    ("VEL2 -100/+100", commands_si.vel2(-0.1, 0.1, P3), "FA FB 06 20 1B FB 04 1B 1F"),
    (
        "DIGOUT FF/01",
        encode_command(Command.DIGOUT, two_bytes_arg(0xFF, 0x01)),
        "FA FB 06 1E 1B FF 00 1D 1B",
    ),
    (
        "DIGOUT 01/01",
        encode_command(Command.DIGOUT, two_bytes_arg(0x01, 0x01)),
        "FA FB 06 1E 3B 01 01 1F 3C",
    ),
    (
        "PTUPOS 1/0x96",
        encode_command(Command.PTUPOS, two_bytes_arg(1, 0x96)),
        "FA FB 06 29 3B 96 01 BF 3C",
    ),
    (
        "SIM_MESSAGE comStr",
        encode_command(Command.SIM_MESSAGE, "hi", str_form="counted_nul"),
        "FA FB 08 EE 2B 02 68 69 00 59 93",
    ),
    (
        "SIM_MESSAGE comStrN",
        encode_command(Command.SIM_MESSAGE, "hi"),
        "FA FB 07 EE 2B 02 68 69 F0 FA",
    ),
    ("SIM_STAT 2", commands_si.sim_stat(2), "FA FB 06 ED 3B 02 00 EF 3B"),
    (
        "SIM_SET_POSE",
        encode_sim_set_pose(1000, -2000, 90),
        "FA FB 10 E0 00 E8 03 00 00 30 F8 FF FF 5A 00 00 00 52 FA",
    ),
    (
        "SIM_SET_POSE SI",
        commands_si.sim_set_pose(1.0, -2.0, math.pi / 2),
        "FA FB 10 E0 00 E8 03 00 00 30 F8 FF FF 5A 00 00 00 52 FA",
    ),
]


@pytest.mark.parametrize(("name", "got", "want"), VECTORS, ids=[v[0] for v in VECTORS])
def test_golden_command_vectors(name: str, got: bytes, want: str) -> None:
    assert got == h(want)


def test_p2os_seto_form_decodes() -> None:
    raw = h("FA FB 04 07 3B 07 3B")
    assert frame(h("07 3B")) == raw  # §8.2 "SETO as p2os sends it"
    c = decode_command(Packet.from_bytes(raw))
    assert (c.command, c.value, c.data, c.name) == (7, None, None, "SETO")


@pytest.mark.parametrize(
    ("raw", "value"),
    [
        ("FA FB 06 0B 3B 2C 01 37 3C", 300),
        ("FA FB 06 0B 1B 2C 01 37 1C", -300),
        ("FA FB 06 20 3B FB 05 1B 40", 1531),
        ("FA FB 06 20 1B FB 04 1B 1F", -1275),
        ("FA FB 06 1E 1B FF 00 1D 1B", -255),
    ],
)
def test_decode_int_args(raw: str, value: int) -> None:
    c = decode_command(Packet.from_bytes(h(raw)))
    assert c.value == value and c.data is None


def test_decode_vel2_like_mobilesim() -> None:
    assert split_vel2(1531) == (100, -100)
    assert split_vel2(-1275) == (-100, 100)
    assert split_two_bytes(-255) == (0xFF, 0x01)
    assert split_two_bytes(two_bytes_arg(1, 0x96)) == (1, 0x96)


@pytest.mark.parametrize("form", ["counted", "counted_nul"])
def test_decode_string_forms(form: str) -> None:
    raw = encode_command(Command.SIM_MESSAGE, "hello", str_form=form)  # type: ignore[arg-type]
    c = decode_command(Packet.from_bytes(raw))
    assert c.data == b"hello" and c.value is None


def test_decode_raw_data_forms() -> None:
    sim_ctrl = encode_command(Command.SIM_CTRL, b"\x01\x00\x03\x00abc", str_form="raw")
    c = decode_command(Packet.from_bytes(sim_ctrl))
    assert c.data == b"\x01\x00\x03\x00abc"
    pose = decode_command(Packet.from_bytes(encode_sim_set_pose(1000, -2000, 90)))
    assert decode_sim_set_pose(pose) == (1000, -2000, 90)
    assert decode_command(Packet(Command.STOP)).data is None


@pytest.mark.parametrize("bad", [32768, -32768, 40000, -99999])
def test_int_out_of_range_raises(bad: int) -> None:
    with pytest.raises(ValueError, match="32767"):
        encode_command(Command.VEL, bad)


def test_argument_errors() -> None:
    assert encode_command(Command.VEL, 32767) == encode_command(11, 32767)
    with pytest.raises(ValueError):
        encode_command(256)
    with pytest.raises(ValueError):
        encode_command(Command.SAY, "x" * 200)
    assert encode_command(Command.SAY, "x" * 199)
    with pytest.raises(ValueError):
        encode_command(Command.SIM_CTRL, b"x" * 201, str_form="raw")
    with pytest.raises(ValueError):
        encode_command(Command.SAY, "é€")
    with pytest.raises(ValueError):
        encode_command(Command.VEL, 1.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        vel2_arg(20 * 128, 0)  # ARIA would clamp to +128 and wrap to -128 (§9.2)
    with pytest.raises(ValueError):
        two_bytes_arg(0x80, 0x00)  # 0x8000 has no sign/magnitude form
    assert ArgType.NINT == 0x1B


@pytest.mark.parametrize(
    "call",
    [
        lambda: commands_si.vel(33.0),
        lambda: commands_si.vel(float("nan")),
        lambda: commands_si.rvel(math.radians(40000)),
        lambda: commands_si.setv(-0.1),
        lambda: commands_si.setrv(-0.1),
        lambda: commands_si.move(40.0),
        lambda: commands_si.vel2(2.6, 0.0, P3),
        lambda: commands_si.vel2(float("inf"), 0.0, P3),
        lambda: commands_si.encoder(3),
        lambda: commands_si.bumpstall(4),
        lambda: commands_si.head(float("nan")),
        lambda: commands_si.sim_set_pose(1e9, 0.0, 0.0),
    ],
)
def test_si_helpers_range_checked(call: object) -> None:
    with pytest.raises(ValueError):
        call()  # type: ignore[operator]


def test_si_rounding_and_heading_normalisation() -> None:
    assert commands_si.vel(0.2996) == commands_si.vel(0.3)
    assert commands_si.head(-math.pi / 2) == encode_command(Command.HEAD, -90)
    assert commands_si.head(3 * math.pi / 2) == encode_command(Command.HEAD, -90)
    assert commands_si.head(math.pi) == encode_command(Command.HEAD, 180)
    assert commands_si.vel2(0.109, -0.091, P3) == commands_si.vel2(0.1, -0.1, P3)


def test_command_table_covers_fact_sheet() -> None:
    assert Command.PULSE is Command.SYNC0 and Command.OPEN is Command.SYNC1
    assert Command.VEL2 == 32 and Command.SIM_EXIT == 239 and Command.MAINTENANCE == 255
    sim = {c.name for c in Command if c.name.startswith("SIM_")}
    assert len(sim) == 11
