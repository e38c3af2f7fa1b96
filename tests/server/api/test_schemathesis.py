"""schemathesis against the base station's own OpenAPI schema: for every operation, generated
requests (valid and invalid) never get a 5xx, every response matches the schema, and the
operations that need a token refuse requests without one."""

from __future__ import annotations

import json
import threading
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import schemathesis
import uvicorn
from hypothesis import HealthCheck, given, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import ignored_auth, response_schema_conformance

from server.app import create_app
from server.core.config import Settings
from tests.helpers.api import ADMIN_TOKEN, rectangle
from vehicle_agent.sim.harness import free_port

AUTH = {"Authorization": f"Bearer {ADMIN_TOKEN}"}


@pytest.fixture(scope="module")
def base_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """The base station on a real HTTP port (uvicorn in a thread), seeded with a field and a
    vehicle for the generated ids to find."""
    data: Path = tmp_path_factory.mktemp("schemathesis")
    app = create_app(
        Settings(
            data_dir=data,
            zenoh_listen=[f"tcp/127.0.0.1:{free_port()}"],
            admin_token=ADMIN_TOKEN,
            secret_key="s" * 48,
        )
    )
    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="error"))
    th = threading.Thread(target=server.run, daemon=True)
    th.start()
    deadline = time.time() + 30
    while not server.started and time.time() < deadline:
        time.sleep(0.05)
    url = f"http://127.0.0.1:{port}"
    for path, body in (
        ("/api/v1/fields", {"name": "f", "boundary": rectangle()}),
        ("/api/v1/vehicles", {"id": "av01"}),
    ):
        req = urllib.request.Request(
            url + path,
            data=json.dumps(body).encode(),
            headers={**AUTH, "Content-Type": "application/json"},
        )
        urllib.request.urlopen(req, timeout=10).close()
    yield url
    server.should_exit = True
    th.join(10)


def test_the_api_holds_to_its_schema(base_url: str) -> None:
    """Every operation, up to 25 generated requests each (valid and invalid bodies, paths and
    queries), with the token: no 5xx, every response as the schema says, and no operation
    that answers the same without the token."""
    schema = schemathesis.openapi.from_url(f"{base_url}/api/v1/openapi.json")
    checks = [not_a_server_error, response_schema_conformance, ignored_auth]
    ran = []
    for result in schema.get_all_operations():
        op = result.ok()  # type: ignore[union-attr]  # an Err raises: the schema is broken

        @given(case=op.as_strategy())
        @settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
        def check(case: Any) -> None:
            case.call_and_validate(headers=AUTH, checks=checks)

        check()
        ran.append(op.label)
    assert len(ran) >= 15, ran
