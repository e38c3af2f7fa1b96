"""The planning path of the API under bad input and load: limits named in the 422, a full
pool a 503 with Retry-After, and listing jobs or following one never loading a mission."""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import event

from server import supervisor
from server.api.routes import events
from server.app import create_app
from server.core.config import Settings
from tests.helpers.api import admin_headers, rectangle

JOB = {"row_spacing": 0.5, "sowing_direction_deg": 0.0, "headland_m": 4.0,
       "sampling": {"spacing_m": 10.0, "every_lanes": 4}}  # fmt: skip
# 400 m x 250 m: 10 ha
HA10 = rectangle(10.0, 250 / 60)


def _field(c: TestClient, boundary: dict[str, Any]) -> str:
    r = c.post("/api/v1/fields", json={"name": "f", "boundary": boundary}, headers=admin_headers())
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


@pytest.mark.parametrize(
    ("change", "loc"),
    [
        ({"row_spacing": 1e-9}, ["body", "row_spacing"]),
        ({"row_spacing": 1.3e-9}, ["body", "row_spacing"]),
        ({"sampling": {"spacing_m": 0.01, "every_lanes": 1}, "speed": 0.05},
         ["body", "sampling", "spacing_m"]),
        ({"mode": "sampling", "sampling": {"spacing_m": 0.3, "every_lanes": 1}, "speed": 0.1},
         ["body", "sampling", "spacing_m"]),
    ],
)  # fmt: skip
def test_a_plan_over_the_limits_is_a_422_naming_the_input(
    client: TestClient, change: dict[str, Any], loc: list[str]
) -> None:
    fid = _field(client, HA10)
    for path in ("/api/v1/jobs/preview", "/api/v1/jobs"):
        t0 = time.monotonic()
        r = client.post(path, json={**JOB, "field_id": fid, **change}, headers=admin_headers())
        assert r.status_code == 422, r.text
        assert r.json()["detail"][0]["loc"] == loc
        assert time.monotonic() - t0 < 30.0  # refused before anything was built
    assert client.get("/api/v1/jobs", headers=admin_headers()).json() == []  # none stored


def test_a_full_pool_is_a_503_with_retry_after(settings_for: Callable[..., Settings]) -> None:
    import time as t

    with TestClient(create_app(settings_for(plan_workers=1, plan_queue=0))) as c:
        fid = _field(c, rectangle())
        pool = c.app.state.agbot.plans  # type: ignore[attr-defined]
        assert c.portal is not None
        busy = c.portal.start_task_soon(pool.run, t.sleep, 60.0)  # the one worker taken
        try:
            deadline = t.monotonic() + 10
            while pool.admitted == 0 and t.monotonic() < deadline:
                t.sleep(0.01)
            r = c.post("/api/v1/jobs/preview", json={**JOB, "field_id": fid},
                       headers=admin_headers())  # fmt: skip
            assert r.status_code == 503, r.text
            assert int(r.headers["Retry-After"]) >= 1
            assert c.get("/api/v1/health").status_code == 200  # the rest answers meanwhile
        finally:
            busy.cancel()
        deadline = t.monotonic() + 10
        while pool.admitted and t.monotonic() < deadline:
            t.sleep(0.01)
        r = c.post("/api/v1/jobs/preview", json={**JOB, "field_id": fid}, headers=admin_headers())
        assert r.status_code == 200, r.text  # the slot freed once the plan was cancelled


@pytest.fixture
def statements(client: TestClient) -> Iterator[list[str]]:
    """The SQL the app runs from now on, but the supervisor's."""
    seen: list[str] = []
    engine = client.app.state.agbot.engine  # type: ignore[attr-defined]

    def record(_c: Any, _cur: Any, statement: str, *_: Any) -> None:
        if threading.current_thread().name != supervisor.THREAD:
            seen.append(statement)

    event.listen(engine, "before_cursor_execute", record)
    yield seen
    event.remove(engine, "before_cursor_execute", record)


BIG = re.compile(r"jobs\.(mission|plan_geojson)\b")


def test_listing_jobs_and_their_events_never_load_a_mission(
    client: TestClient, statements: list[str]
) -> None:
    h = admin_headers()
    fid = _field(client, rectangle())
    ids = [client.post("/api/v1/jobs", json={**JOB, "field_id": fid}, headers=h).json()["id"]
           for _ in range(3)]  # fmt: skip
    plan = client.get(f"/api/v1/jobs/{ids[0]}/plan", headers=h).json()
    statements.clear()
    listed = client.get("/api/v1/jobs", headers=h).json()
    one = client.get(f"/api/v1/jobs/{ids[0]}", headers=h).json()
    seen = events._read(client.app.state.agbot.sessions, ids[0])  # type: ignore[attr-defined]
    assert statements, "nothing was recorded"
    assert not [s for s in statements if BIG.search(s)], statements
    # and the counts are the mission's
    assert [j["legs_total"] for j in listed] == [len(plan["legs"])] * 3
    assert one["legs_total"] == len(plan["legs"])
    assert seen is not None
    assert seen.mission_id == plan["mission_id"] and seen.frame == plan["frame"]
    assert seen.legs_total == len(plan["legs"])
    # the routes that return the mission still do
    statements.clear()
    assert client.get(f"/api/v1/jobs/{ids[0]}/plan.geojson", headers=h).status_code == 200
    assert [s for s in statements if BIG.search(s)]
