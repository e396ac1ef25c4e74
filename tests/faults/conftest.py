from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from .harness import Rig


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "soak: long fault scenario, run with PIONEER_SOAK=1")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if os.environ.get("PIONEER_SOAK") == "1":
        return
    skip = pytest.mark.skip(reason="long scenario: set PIONEER_SOAK=1 (or run bench/soak.py)")
    here = Path(__file__).parent
    for item in items:
        if "soak" in item.keywords and here in item.path.parents:
            item.add_marker(skip)


@pytest.fixture
def rig(tmp_path: Path) -> Iterator[Rig]:
    r = Rig(tmp_path)
    yield r
    r.close()


@pytest.fixture
def direct_rig(tmp_path: Path) -> Iterator[Rig]:
    """Emulator -> daemon without linetap, for tests that inject no line fault (one process
    less to start and wait for)."""
    r = Rig(tmp_path, tap=False)
    yield r
    r.close()
