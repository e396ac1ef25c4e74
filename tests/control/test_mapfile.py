"""control.mapfile: MobileRobots .map text -> MapData (SI), and MapFormatError with line numbers."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from control.mapfile import MapFormatError, load_map, parse_map

SMALL = """2D-Map
MinPos: -1000 -2000
MaxPos: 5000 2000
NumPoints: 2
LineMinPos: 0 -1500
LineMaxPos: 6000 1500
NumLines: 2
Resolution: 20
Cairn: RobotHome 500 -250 90 "" ICON "home"
Cairn: Goal 3000 0 0 "" ICON "Goal One"
Cairn: GoalWithHeading 4000 500 45 "desc" ICON "g2"
Cairn: ForbiddenArea 0 0 0 "" ICON "keep out" 100 200 300 400
LINES
0 1500 6000 1500
0 -1500 6000 -1500
DATA
100 200
-300 400
"""


def test_small_map_loads_to_si_segments_goals_home() -> None:
    m = parse_map(SMALL, "small.map")
    assert m.segments == ((0.0, 1.5, 6.0, 1.5), (0.0, -1.5, 6.0, -1.5))
    assert m.points == ((0.1, 0.2), (-0.3, 0.4))
    assert m.min_pos == (-1.0, -2.0) and m.max_pos == (5.0, 2.0)
    assert m.resolution == pytest.approx(0.02)
    assert m.goals == {"Goal One": (3.0, 0.0, 0.0), "g2": pytest.approx((4.0, 0.5, math.pi / 4))}
    assert m.home == pytest.approx((0.5, -0.25, math.pi / 2))
    (area,) = m.objects_of("ForbiddenArea")
    assert area.name == "keep out" and area.extent == pytest.approx((0.1, 0.2, 0.3, 0.4))
    assert area.line == 12
    assert m.header["LineMinPos"] == "0 -1500"


def test_plain_goal_heading_ignored_and_dock_is_home_without_robothome() -> None:
    m = parse_map(
        '2D-Map-Ex2\nCairn: Goal 1 2 77 "" ICON "a"\nCairn: Dock 0 1000 180 "" ICON "d"\n'
    )
    assert m.goals["a"] == (0.001, 0.002, 0.0)
    assert m.home == pytest.approx((0.0, 1.0, math.pi))
    assert m.segments == () and m.points == ()


@pytest.mark.parametrize(
    ("text", "line", "what"),
    [
        ("3D-Map\n", 1, "expected the header '2D-Map'"),
        ("2D-Map\nMinPos: 1\n", 2, "MinPos: x y (mm)"),
        ("2D-Map\nLINES\n0 0 100\n", 3, "x1 y1 x2 y2"),
        ("2D-Map\nLINES\n0 0 1 1 5\n", 3, "4 numbers in LINES"),
        ("2D-Map\nDATA\n1 2\nfoo bar\n", 4, "a point 'x y'"),
        ('2D-Map\nCairn: Goal 1 2 "" ICON "a"\n', 2, "Cairn: expected"),
        ('2D-Map\nCairn: Goal 1 2 3 "" ICON "a\n', 2, "unbalanced quotes"),
        ('2D-Map\nCairn: Goal x 2 3 "" ICON "a"\n', 2, "x y th numbers"),
        ("2D-Map\nNumLines: -2\n", 2, "expected a count"),
        ("2D-Map\nNumLines: 3\n", 2, "no LINES section"),
        ("2D-Map\nthis is not a key\n", 2, "Key: value"),
    ],
)
def test_malformed_maps_name_the_line(text: str, line: int, what: str) -> None:
    with pytest.raises(MapFormatError) as e:
        parse_map(text, "bad.map")
    assert e.value.line == line and e.value.source == "bad.map"
    assert f"bad.map:{line}:" in str(e.value) and what in str(e.value)


def test_load_map_reads_a_file(tmp_path: Path) -> None:
    p = tmp_path / "small.map"
    p.write_text(SMALL, encoding="latin-1")
    m = load_map(p)
    assert m.source == str(p) and len(m.segments) == 2
