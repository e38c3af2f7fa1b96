"""GET /jobs reads its rows again once anything is written (server/changes.py): through the
app's sessions, through any other session in the process, with an UPDATE statement; a write
outside the ORM is seen within the cache's second."""

from __future__ import annotations

import time

import sqlalchemy as sa
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker

from server import crud
from server.core.db import transaction
from server.models import JobRow
from tests.helpers.api import admin_headers, rectangle


def _names(client: TestClient) -> list[str]:
    r = client.get("/api/v1/jobs", headers=admin_headers())
    assert r.status_code == 200, r.text
    return [j["name"] for j in r.json()]


def _add_job(s: Session, name: str) -> str:
    fid = crud.create_field(s, name=name, boundary=rectangle(), holes=[], area_m2=1.0).id
    job = crud.create_job(s, name=name, field_id=fid, vehicle_id=None, spec={}, start_at=None)
    return job.id


def test_the_job_list_follows_every_write(
    client: TestClient, sessions: sessionmaker[Session]
) -> None:
    app_sessions = client.app.state.agbot.sessions  # type: ignore[attr-defined]
    assert _names(client) == []
    assert _names(client) == []  # the empty list, now from the cache
    with transaction(app_sessions) as s:
        job_id = _add_job(s, "a")
    assert _names(client) == ["a"]
    with transaction(sessions) as s:  # another engine, another session factory
        row = s.get(JobRow, job_id)
        assert row is not None
        row.name = "b"
    assert _names(client) == ["b"]
    with transaction(sessions) as s:
        s.execute(sa.update(JobRow).where(JobRow.id == job_id).values(name="c"))
    assert _names(client) == ["c"]
    with sessions() as s:  # a write rolled back changes nothing, and is not seen
        row = s.get(JobRow, job_id)
        assert row is not None
        row.name = "never"
        s.flush()
        s.rollback()
    assert _names(client) == ["c"]
    # outside the ORM: seen once the cache's second is over
    with sessions.kw["bind"].begin() as conn:
        conn.execute(sa.text("UPDATE jobs SET name = 'd'"))
    time.sleep(1.1)
    assert _names(client) == ["d"]
