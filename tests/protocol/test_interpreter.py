"""SipInterpreter: 15-bit (ARCOS) and 16-bit (MobileSim) counter unwrapping, SI conversion."""

from __future__ import annotations

import itertools
import math

import pytest

from protocol import Sip, SipInterpreter, SonarReading, params_for, wrap_angle


def run(params_name: str, raws: list[tuple[int, int]]) -> list[tuple[float, float]]:
    it = SipInterpreter(params_for(params_name))
    return [(s.x, s.y) for s in (it.update(Sip(x=x, y=y)) for x, y in raws)]


def test_15bit_wrap_forward_and_back() -> None:
    # ARCOS: 15-bit counter, p3dx-sh 1 mm per unit; crossing 0x7FFF -> 0 and back again
    raws = [(0x7FF0, 0x0010), (0x7FFF, 0x0000), (0x0005, 0x7FF0), (0x0020, 0x7F00)]
    xs = run("p3dx-sh", raws)
    base_x, base_y = xs[0]
    assert base_x == pytest.approx(-0.016) and base_y == pytest.approx(0.016)
    got = [(round((x - base_x) * 1000), round((y - base_y) * 1000)) for x, y in xs]
    assert got == [(0, 0), (15, -16), (21, -32), (48, -272)]
    # and backwards across the wrap
    back = run("p3dx-sh", [(0x0008, 0), (0x7FF8, 0), (0x7F00, 0)])
    assert [round(x * 1000) for x, _ in back] == [8, -8, -256]


def test_16bit_mobilesim_counter() -> None:
    # MobileSim sends a 16-bit accumulation: -5 mm is 0xFFFB; it also crosses 0x7FFF -> 0x8000
    xs = run("p3dx-sh", [(0xFFFB, 0), (0x0003, 0), (0xFFF0, 0)])
    assert [round(x * 1000) for x, _ in xs] == [-5, 3, -16]
    it = SipInterpreter(params_for("p3dx-sh"))
    x = 30000
    out = []
    while x < 70000:  # 16-bit: 30000 .. 0xFFFF .. wraps past 65535 too
        out.append(it.update(Sip(x=x & 0xFFFF)).x)
        x += 1500
    assert out[0] == pytest.approx(30000 / 1000 - 32.768)  # first value read as signed 15-bit
    steps = [b - a for a, b in itertools.pairwise(out)]
    assert steps == pytest.approx([1.5] * len(steps))


def test_15bit_long_drive_accumulates_beyond_counter_range() -> None:
    p = params_for("p3dx")  # 0.485 mm per unit
    it = SipInterpreter(p)
    raw = 0
    for _ in range(200):  # 200 x 2000 units, far past 2^15
        it.update(Sip(x=raw & 0x7FFF))
        raw += 2000
    st = it.update(Sip(x=raw & 0x7FFF))
    assert st.x == pytest.approx(raw * 0.485 / 1000)
    it = SipInterpreter(p)  # a new connection gets a new interpreter: backwards from the origin
    raw = 0
    for _ in range(100):
        st = it.update(Sip(x=raw & 0x7FFF))
        raw -= 3000
    assert st.x == pytest.approx((raw + 3000) * 0.485 / 1000)


@pytest.mark.parametrize(
    ("name", "dist", "rng"), [("p2dx", 0.84, 0.268), ("p3dx", 0.485, 1.0), ("p3dx-sh", 1.0, 1.0)]
)
def test_conversion_factors(name: str, dist: float, rng: float) -> None:
    it = SipInterpreter(params_for(name))
    st = it.update(
        Sip(
            x=1000,
            y=100,
            th=-1024,
            left_vel=-50,
            right_vel=50,
            battery=131,
            sonar=(SonarReading(3, 1000), SonarReading(15, 2000), SonarReading(40, 10)),
        )
    )
    assert st.x == pytest.approx(dist) and st.y == pytest.approx(dist / 10)
    assert st.theta == pytest.approx(-1024 * 0.001534)
    assert st.w == pytest.approx(50 * 0.0056) and st.v == 0.0
    assert st.sonar == pytest.approx({3: rng, 15: 2 * rng})  # disc 40 unknown -> ignored
    assert st.battery_v == pytest.approx(13.1)


def test_battery_prefers_x10_and_rotvel() -> None:
    s = Sip(battery=130, grip_state=0, anport=0, analog=0, digin=0, digout=0, battery_x10=127)
    st = SipInterpreter(params_for("p3dx-sh")).update(s)
    assert st.battery_v == pytest.approx(12.7)


def test_wrap_angle() -> None:
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-7.0) == pytest.approx(-7.0 + 2 * math.pi)
    it = SipInterpreter(params_for("p3dx-sh"))
    for th in range(-4096, 4097, 7):
        t = it.update(Sip(th=th)).theta
        assert -math.pi < t <= math.pi
