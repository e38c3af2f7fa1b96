"""The base station under FastAPI's TestClient, on SQLite and on a real PostgreSQL (the
helpers are in tests/helpers/api.py)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker

from server.app import create_app
from server.core.config import Settings
from server.core.db import make_engine, migrate, session_factory
from tests.helpers.api import base_settings, database_url


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    with database_url(request.param, tmp_path) as url:
        yield url


@pytest.fixture
def settings_for(db_url: str, tmp_path: Path) -> Callable[..., Settings]:
    def make(**changes: Any) -> Settings:
        return base_settings(db_url=db_url, tmp_path=tmp_path, **changes)

    return make


@pytest.fixture
def client(settings_for: Callable[..., Settings]) -> Iterator[TestClient]:
    with TestClient(create_app(settings_for())) as c:
        yield c


@pytest.fixture
def sessions(db_url: str) -> Iterator[sessionmaker[Session]]:
    """Sessions on a database of the newest schema, without an app around it."""
    engine = make_engine(db_url)
    migrate(engine)
    try:
        yield session_factory(engine)
    finally:
        engine.dispose()
