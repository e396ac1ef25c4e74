"""Hypothesis round trips for every packet type, commands and the stream decoder."""

from __future__ import annotations

from dataclasses import fields

from hypothesis import given, settings
from hypothesis import strategies as st

from protocol import (
    Command,
    ConfigPacket,
    EncoderPacket,
    Packet,
    SimStat,
    Sip,
    SonarReading,
    StreamDecoder,
    SyncReply,
    checksum,
    decode_command,
    encode_command,
    split_vel2,
    vel2_arg,
)
from protocol.config import _SPEC as CONFIG_SPEC

settings.register_profile("protocol", max_examples=150, deadline=None)
settings.load_profile("protocol")

u8 = st.integers(0, 0xFF)
s8 = st.integers(-128, 127)
u16 = st.integers(0, 0xFFFF)
s16 = st.integers(-0x8000, 0x7FFF)
u32 = st.integers(0, 0xFFFFFFFF)
s32 = st.integers(-(2**31), 2**31 - 1)
KIND = {"u8": u8, "s8": s8, "u16": u16, "s16": s16, "u32": u32, "s32": s32}
text = st.text(st.characters(min_codepoint=1, max_codepoint=255), max_size=12)

TAIL_KINDS = [
    ("grip_state", u8), ("anport", u8), ("analog", u8), ("digin", u8), ("digout", u8),
    ("battery_x10", u16), ("charge_state", u8), ("rot_vel", s16), ("fault_flags", u16),
    ("lat_vel", s16), ("temperature", s8), ("state_of_charge", s8), ("uc_time", u32),
    ("flags3", u32),
]  # fmt: skip
GROUP_ENDS = [0, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14]  # fields present after k complete groups


@st.composite
def sips(draw: st.DrawFn) -> Sip:
    n_tail = draw(st.sampled_from(GROUP_ENDS))
    tail = {name: draw(s) for name, s in TAIL_KINDS[:n_tail]}
    sonar = draw(st.lists(st.builds(SonarReading, st.integers(0, 31), u16), max_size=32))
    extra = draw(st.binary(max_size=8)) if n_tail == len(TAIL_KINDS) else b""
    return Sip(
        packet_id=draw(st.sampled_from([0x32, 0x33])),
        x=draw(u16), y=draw(u16), th=draw(s16), left_vel=draw(s16), right_vel=draw(s16),
        battery=draw(u8), stall_bumpers=draw(u16), control=draw(s16), flags=draw(u16),
        compass=draw(u8), sonar=tuple(sonar), extra=extra, **tail,
    )  # fmt: skip


@given(sips())
def test_sip_roundtrip(s: Sip) -> None:
    raw = s.to_bytes()
    assert Sip.decode(Packet.from_bytes(raw)) == s
    # §4.1 count: 27 + 3n for the classic layout, + the sizes of the tail groups after DIGOUT
    tail = {0: 0, 5: 0, 6: 2, 7: 3, 8: 5, 9: 7, 10: 9, 11: 10, 12: 11, 13: 15, 14: 19}
    n_tail = len(s.tail_fields)
    if n_tail >= 5:
        assert raw[2] == 27 + 3 * len(s.sonar) + tail[n_tail] + len(s.extra)
    else:
        assert raw[2] == 22 + 3 * len(s.sonar)


@st.composite
def configs(draw: st.DrawFn) -> ConfigPacket:
    k = draw(st.integers(0, len(CONFIG_SPEC)))
    values: dict[str, object] = {}
    for name, kind in CONFIG_SPEC[:k]:
        values[name] = draw(text) if kind == "str" else draw(KIND[kind])
    extra = draw(st.binary(max_size=4)) if k == len(CONFIG_SPEC) else b""
    return ConfigPacket(**values, extra=extra)  # type: ignore[arg-type]


@given(configs())
def test_config_roundtrip(c: ConfigPacket) -> None:
    p = c.to_packet()
    assert ConfigPacket.decode(Packet.from_bytes(p.to_bytes())) == c


@given(s32, s32)
def test_encoder_roundtrip(left: int, right: int) -> None:
    e = EncoderPacket(left, right)
    assert EncoderPacket.decode(Packet.from_bytes(e.to_bytes())) == e


@given(text, text, text)
def test_sync_reply_roundtrip(a: str, b: str, c: str) -> None:
    r = SyncReply(a, b, c)
    assert SyncReply.decode(Packet.from_bytes(r.to_bytes())) == r


@st.composite
def simstats(draw: st.DrawFn) -> SimStat:
    blocks = draw(st.integers(0, 2))
    gps = [draw(s32) for _ in range(4)] if blocks >= 1 else [None] * 4
    odom = [draw(s32) for _ in range(3)] if blocks == 2 else [None] * 3
    return SimStat(
        draw(u32), draw(u16), draw(u16), draw(u16), draw(s32), draw(s32), draw(s32), draw(s32),
        lat=gps[0], lon=gps[1], alt=gps[2], dop=gps[3],
        odom_err_x=odom[0], odom_err_y=odom[1], odom_err_th=odom[2],
        str1=draw(text), str2=draw(text),
    )  # fmt: skip


@given(simstats())
def test_simstat_roundtrip(s: SimStat) -> None:
    assert SimStat.decode(Packet.from_bytes(s.to_bytes())) == s


@given(u8, st.binary(max_size=246))
def test_packet_roundtrip(pid: int, payload: bytes) -> None:
    p = Packet(pid, payload)
    raw = p.to_bytes()
    assert Packet.from_bytes(raw) == p and raw[2] == len(payload) + 3
    assert checksum(raw[3:-2]) == raw[-2] << 8 | raw[-1]


@given(u8, st.integers(-32767, 32767))
def test_int_command_roundtrip(cmd: int, value: int) -> None:
    c = decode_command(Packet.from_bytes(encode_command(cmd, value)))
    assert (c.command, c.value, c.data) == (cmd, value, None)


@given(
    st.sampled_from([c for c in Command if c != Command.SIM_CTRL]),
    st.binary(max_size=199),
    st.sampled_from(["counted", "counted_nul"]),
)
def test_string_command_roundtrip(cmd: Command, data: bytes, form: str) -> None:
    c = decode_command(Packet.from_bytes(encode_command(cmd, data, str_form=form)))  # type: ignore[arg-type]
    assert c.data == data and c.value is None


@given(st.binary(max_size=200))
def test_raw_data_command_roundtrip(data: bytes) -> None:
    c = decode_command(Packet.from_bytes(encode_command(Command.SIM_CTRL, data, str_form="raw")))
    assert c.data == (data or None) or (data == b"" and c.data == b"")


@given(st.integers(-127, 127), st.integers(-127, 127), st.sampled_from([1, 4, 20]))
def test_vel2_roundtrip(lu: int, ru: int, div: int) -> None:
    v = vel2_arg(lu * div, ru * div, div)
    back = decode_command(Packet.from_bytes(encode_command(Command.VEL2, v)))
    assert back.value is not None and split_vel2(back.value, div) == (lu * div, ru * div)


@given(st.lists(st.tuples(u8, st.binary(max_size=246)), max_size=12), st.data())
def test_stream_roundtrip_any_chunking(pkts: list[tuple[int, bytes]], data: st.DataObject) -> None:
    packets = [Packet(i, p) for i, p in pkts]
    stream = b"".join(p.to_bytes() for p in packets)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=10)))
    d = StreamDecoder()
    got: list[Packet] = []
    prev = 0
    for c in [*cuts, len(stream)]:
        got += d.feed(stream[prev:c])
        prev = c
    assert got == packets and d.buffered == 0


@given(st.lists(st.binary(max_size=600), max_size=20), st.sampled_from([6, 64, 300, 4096]))
def test_stream_never_raises_and_stays_bounded(chunks: list[bytes], max_buffer: int) -> None:
    d = StreamDecoder(max_buffer=max_buffer)
    for c in chunks:
        d.feed(c)
        assert d.buffered <= max(max_buffer, 252)
    d.drop_partial()


def test_sip_field_order_matches_fact_sheet() -> None:
    names = [f.name for f in fields(Sip)]
    assert names[:12] == [
        "packet_id", "x", "y", "th", "left_vel", "right_vel", "battery", "stall_bumpers",
        "control", "flags", "compass", "sonar",
    ]  # fmt: skip
    assert names[12:-1] == [n for n, _ in TAIL_KINDS]
