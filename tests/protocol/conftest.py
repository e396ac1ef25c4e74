"""Shared helpers for the protocol tests: the real ARIA <-> AMRISim capture."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

CAPTURE = Path(__file__).parent / "data" / "aria-amrisim-session.log"


@dataclass(frozen=True)
class CapturedPacket:
    t: float
    direction: str  # "C>R" host to robot, "R>C" robot to host
    data: bytes


def load_capture() -> list[CapturedPacket]:
    out = []
    for line in CAPTURE.read_text().splitlines():
        if not line.strip():
            continue
        t, direction, *hexbytes = line.split()
        out.append(CapturedPacket(float(t), direction, bytes.fromhex("".join(hexbytes))))
    return out


@pytest.fixture(scope="session")
def capture() -> list[CapturedPacket]:
    return load_capture()


def h(s: str) -> bytes:
    return bytes.fromhex(s.replace(" ", ""))
