"""MobileRobots `.map` files (ARIA/ARNL, Mapper3, MobileSim): text in, typed `MapData` out.

Pure (no I/O besides `load_map` reading one file, no numpy): the emulator builds its walls from
it and the onboard daemon can build its map from the same parse. The subset read here and the
rules (units, what is skipped) are in docs/mapfile.md. In short:

* first line `2D-Map` (or `2D-Map-Ex`, `-Ex2`, ...); header lines `Key: values` up to `LINES`
  or `DATA`; `MinPos:`, `MaxPos:`, `NumPoints:`, `NumLines:`, `Resolution:` and `Cairn:` are
  read, other header keys are kept as text in `MapData.header`;
* `LINES`: one `x1 y1 x2 y2` per line; `DATA`: one `x y` per line; both in millimetres;
* `Cairn: TYPE x y th "description" ICON "name" [x1 y1 x2 y2]`, x/y in mm, th in degrees;
  rectangles/lines (ForbiddenArea, ForbiddenLine, sector RobotHome) carry the from/to corners.

Everything in `MapData` is SI: metres and radians, in the map's frame (x, y as in the file).
"""

from __future__ import annotations

import math
import shlex
from dataclasses import dataclass, field
from pathlib import Path

Pose = tuple[float, float, float]
Segment = tuple[float, float, float, float]

MM = 0.001  # the file's unit
GOAL_TYPES = frozenset({"Goal", "GoalWithHeading"})
HOME_TYPES = frozenset({"RobotHome", "Dock"})
_HEADING_TYPES = frozenset({"GoalWithHeading", "Dock", "RobotHome"})  # th is meaningful


class MapFormatError(ValueError):
    """A malformed map; the message names the source, the line number and what was expected."""

    def __init__(self, source: str, line: int, message: str) -> None:
        super().__init__(f"{source}:{line}: {message}")
        self.source = source
        self.line = line


@dataclass(frozen=True)
class MapObject:
    """One `Cairn:` object. Pose in m/rad; `extent` = from/to corners (m) for lines/rectangles."""

    kind: str
    name: str
    pose: Pose
    description: str = ""
    extent: Segment | None = None
    line: int = 0  # line number in the file


@dataclass(frozen=True)
class MapData:
    """A parsed map: walls (`segments`, m), scan points (m), named goals and the home pose."""

    segments: tuple[Segment, ...]
    points: tuple[tuple[float, float], ...]
    objects: tuple[MapObject, ...]
    min_pos: tuple[float, float] | None = None  # of DATA, m (header)
    max_pos: tuple[float, float] | None = None
    resolution: float | None = None  # m (header `Resolution:`, mm in the file)
    header: dict[str, str] = field(default_factory=dict)  # other header lines, raw text
    source: str = "<text>"

    @property
    def goals(self) -> dict[str, Pose]:
        """Goal and GoalWithHeading objects by name (first wins; theta 0 for a plain Goal)."""
        out: dict[str, Pose] = {}
        for o in self.objects:
            if o.kind in GOAL_TYPES and o.name not in out:
                out[o.name] = o.pose
        return out

    @property
    def home(self) -> Pose | None:
        """The first RobotHome (else the first Dock) pose; a sector home gives its centre."""
        for kinds in (("RobotHome",), ("Dock",)):
            for o in self.objects:
                if o.kind in kinds:
                    if o.extent is not None:
                        x1, y1, x2, y2 = o.extent
                        return ((x1 + x2) / 2.0, (y1 + y2) / 2.0, o.pose[2])
                    return o.pose
        return None

    def objects_of(self, kind: str) -> tuple[MapObject, ...]:
        return tuple(o for o in self.objects if o.kind == kind)


def _floats(tokens: list[str], n: int, source: str, line: int, what: str) -> list[float]:
    if len(tokens) < n:
        raise MapFormatError(source, line, f"expected {what}, got {' '.join(tokens)!r}")
    try:
        vals = [float(t) for t in tokens[:n]]
    except ValueError:
        raise MapFormatError(source, line, f"expected {what}, got {' '.join(tokens)!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise MapFormatError(source, line, f"non-finite number in {' '.join(tokens)!r}")
    return vals


def _cairn(rest: str, source: str, line: int) -> MapObject:
    try:
        tok = shlex.split(rest, posix=True)
    except ValueError as e:
        raise MapFormatError(source, line, f"Cairn: unbalanced quotes ({e})") from None
    want = 'TYPE x y th "description" ICON "name"'
    if len(tok) < 7:
        raise MapFormatError(source, line, f"Cairn: expected {want}, got {rest.strip()!r}")
    kind = tok[0]
    x, y, th = _floats(tok[1:4], 3, source, line, f"Cairn: {want} (x y th numbers)")
    desc, name = tok[4], tok[6]
    extent: Segment | None = None
    if len(tok) > 7:
        ex = _floats(tok[7:], 4, source, line, "Cairn: x1 y1 x2 y2 after the name")
        if len(tok) != 11:
            raise MapFormatError(source, line, "Cairn: expected 4 numbers after the name")
        extent = (ex[0] * MM, ex[1] * MM, ex[2] * MM, ex[3] * MM)
    theta = math.radians(th) if kind in _HEADING_TYPES or extent is not None else 0.0
    return MapObject(kind, name, (x * MM, y * MM, theta), desc, extent, line)


def parse_map(text: str, source: str = "<text>") -> MapData:
    """Parse the text of a `.map` file; MapFormatError on anything malformed."""
    lines = text.splitlines()
    if not lines or not lines[0].strip().startswith("2D-Map"):
        first = lines[0].strip() if lines else ""
        raise MapFormatError(source, 1, f"expected the header '2D-Map', got {first!r}")
    header: dict[str, str] = {}
    objects: list[MapObject] = []
    segments: list[Segment] = []
    points: list[tuple[float, float]] = []
    min_pos = max_pos = None
    resolution = None
    num_lines = num_points = None
    section = "header"
    line_of = {"LINES": 0, "DATA": 0}
    for i, raw in enumerate(lines[1:], start=2):
        s = raw.strip()
        if not s or s.startswith(";"):
            continue
        if s in ("LINES", "DATA"):
            section = s
            line_of[s] = i
            continue
        if section == "header" or ":" in s.split()[0]:
            key, sep, rest = s.partition(":")
            if not sep or " " in key:
                raise MapFormatError(source, i, f"expected 'Key: value' in the header, got {s!r}")
            if section != "header" and key not in ("Cairn",):
                raise MapFormatError(source, i, f"header line {key!r} inside {section}")
            vals = rest.split()
            if key == "Cairn":
                objects.append(_cairn(rest, source, i))
            elif key in ("MinPos", "MaxPos"):
                x, y = _floats(vals, 2, source, i, f"{key}: x y (mm)")
                if key == "MinPos":
                    min_pos = (x * MM, y * MM)
                else:
                    max_pos = (x * MM, y * MM)
            elif key in ("NumLines", "NumPoints"):
                (n,) = _floats(vals, 1, source, i, f"{key}: a count")
                if n < 0 or n != int(n):
                    raise MapFormatError(source, i, f"{key}: expected a count, got {rest.strip()}")
                if key == "NumLines":
                    num_lines = int(n)
                else:
                    num_points = int(n)
            elif key == "Resolution":
                (r,) = _floats(vals, 1, source, i, "Resolution: mm")
                resolution = r * MM
            else:
                header[key] = rest.strip()
            continue
        tok = s.split()
        if section == "LINES":
            x1, y1, x2, y2 = _floats(tok, 4, source, i, "a line 'x1 y1 x2 y2' (mm)")
            if len(tok) != 4:
                raise MapFormatError(source, i, f"expected 4 numbers in LINES, got {s!r}")
            if (x1, y1) == (x2, y2):
                continue  # zero-length line: nothing to collide with (Mapper3 writes some)
            segments.append((x1 * MM, y1 * MM, x2 * MM, y2 * MM))
        else:
            x, y = _floats(tok, 2, source, i, "a point 'x y' (mm)")
            if len(tok) != 2:
                raise MapFormatError(source, i, f"expected 2 numbers in DATA, got {s!r}")
            points.append((x * MM, y * MM))
    if num_lines is not None and line_of["LINES"] == 0 and num_lines > 0:
        raise MapFormatError(source, len(lines), f"NumLines: {num_lines} but no LINES section")
    return MapData(
        segments=tuple(segments),
        points=tuple(points),
        objects=tuple(objects),
        min_pos=min_pos,
        max_pos=max_pos,
        resolution=resolution,
        header=header | ({"NumPoints": str(num_points)} if num_points is not None else {}),
        source=source,
    )


def load_map(path: str | Path) -> MapData:
    """Read and parse one `.map` file (latin-1: Mapper3 writes 8-bit names)."""
    p = Path(path)
    return parse_map(p.read_text(encoding="latin-1"), str(p))
