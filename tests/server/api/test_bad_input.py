"""Issue 15's bad input on both databases: each a 4xx naming the field at fault, none a 5xx,
nothing stored changed (tests/helpers/bad_input.py has the cases)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient

from server.app import create_app
from server.core.config import Settings
from tests.helpers.api import ADMIN_TOKEN, admin_headers, database_url
from tests.helpers.bad_input import CASES, Case, World, make_world, send, stored
from vehicle_agent.sim.harness import free_port


@pytest.fixture(scope="module", params=["sqlite", "postgresql"])
def world(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[tuple[TestClient, World]]:
    """One base station per database for all the cases (each leaves it as it found it)."""
    tmp = tmp_path_factory.mktemp(f"bad-{request.param}")
    with database_url(request.param, tmp) as url:
        settings = Settings(
            data_dir=tmp / "data", db_url=url, zenoh_listen=[f"tcp/127.0.0.1:{free_port()}"],
            admin_token=ADMIN_TOKEN, secret_key="k" * 48, max_upload_mb=8,
        )  # fmt: skip
        with TestClient(create_app(settings)) as c:
            yield c, make_world(c, admin_headers(), tmp)


def _text(r: Any) -> str:
    return r.text if isinstance(r.text, str) else ""


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input_is_a_4xx_naming_the_field_and_stores_nothing(
    world: tuple[TestClient, World], case: Case
) -> None:
    c, w = world
    h = admin_headers()
    before = stored(c, h, w)
    r = send(c, case, w, h)
    assert r.status_code in case.statuses, (r.status_code, r.text[:500])
    assert case.names in _text(r), r.text[:500]
    assert stored(c, h, w) == before
