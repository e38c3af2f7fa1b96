"""The browser tests' base station (the helpers are in tests/helpers/browser.py)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.helpers.browser import Base, running_base


@pytest.fixture
def base(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[Base]:
    """The base station; `{"viser": True}` as the fixture's parameter adds its 3D view,
    `{"rehearser": True}` the real rehearser (`agbot rehearse` processes), any other key is
    a setting (`tiles`, `telemetry_lost_s`)."""
    with running_base(tmp_path / "base", getattr(request, "param", {})) as b:
        yield b
