"""Fixtures shared by every test package."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

MapWriter = Callable[..., Path]


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "serial: a load test whose figures need the machine to itself; `make test` runs these "
        "after the parallel part, one at a time",
    )


@pytest.fixture
def map_file(tmp_path: Path) -> MapWriter:
    """Write a MobileRobots ``.map`` world (text) into this test's directory; returns its path.
    ``name`` is the file's stem (the world's name)."""

    def write(text: str, name: str = "corridor") -> Path:
        p = tmp_path / f"{name}.map"
        p.write_text(text)
        return p

    return write
