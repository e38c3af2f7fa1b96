"""Reads write nothing: every GET route of the API, called for a planned job and for a running
one whose vehicle's record is ahead of its row, with photos, runs no INSERT, UPDATE or DELETE
(the job supervisor's own writes, on its thread, are not the routes'); and the running job's
answer still shows the vehicle's progress."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import event

from protocol.messages import LegDone
from server import supervisor
from tests.helpers.api import admin_headers, farmer, heartbeat, rectangle
from tests.helpers.photos import soil_photo

JOB = {"row_spacing": 0.5, "sowing_direction_deg": 0.0, "headland_m": 4.0,
       "sampling": {"spacing_m": 10.0, "every_lanes": 4}}  # fmt: skip
WRITES = ("INSERT", "UPDATE", "DELETE")


@pytest.fixture
def writes(client: TestClient) -> Iterator[list[str]]:
    """The writing statements run from now on, but the supervisor's."""
    seen: list[str] = []

    def count(_conn: Any, _cursor: Any, statement: str, *_: Any) -> None:
        if threading.current_thread().name == supervisor.THREAD:
            return
        if statement.lstrip().split(None, 1)[0].upper() in WRITES:
            seen.append(statement)

    engine = client.app.state.agbot.engine  # type: ignore[attr-defined]
    event.listen(engine, "before_cursor_execute", count)
    try:
        yield seen
    finally:
        event.remove(engine, "before_cursor_execute", count)


def _job(c: TestClient, h: dict[str, str], fid: str, **extra: Any) -> dict[str, Any]:
    r = c.post("/api/v1/jobs", json={**JOB, "field_id": fid, **extra}, headers=h)
    assert r.status_code == 201, r.text
    return dict(r.json())


def _photographed(c: TestClient, h: dict[str, str], job_id: str, seed: int) -> str:
    """The job with a photo at each of its first three samples (photos of their own: a photo
    is stored by its bytes); one photo's sha256."""
    plan = c.get(f"/api/v1/jobs/{job_id}/plan", headers=h).json()
    samples = [w["id"] for w in plan["waypoints"] if w["kind"] == "sample"][:3]
    sha = ""
    for k, sample in enumerate(samples):
        r = c.post(
            f"/api/v1/jobs/{job_id}/photos",
            data={"sample_id": sample},
            files={"file": ("p.jpg", soil_photo(green=0.1 * k, seed=seed + k), "image/jpeg")},
            headers=h,
        )
        assert r.status_code == 201, r.text
        sha = r.json()["sha256"]
    return sha


def _gets(c: TestClient) -> set[str]:
    """The API's GET routes, as its OpenAPI schema lists them."""
    paths = c.get("/api/v1/openapi.json").json()["paths"]
    return {path for path, ops in paths.items() if "get" in ops}


def _first_event(c: TestClient, url: str, h: dict[str, str]) -> tuple[int, str]:
    """The status and first event of a job's event stream (left then: a running job's does
    not end)."""
    with c.stream("GET", url, headers=h) as r:
        lines = r.iter_lines()
        return r.status_code, next(line for line in lines if line.startswith("event: "))


def test_no_get_route_writes(client: TestClient, writes: list[str]) -> None:
    h = farmer(client)
    fid = client.post(
        "/api/v1/fields", json={"name": "f", "boundary": rectangle()}, headers=h
    ).json()["id"]
    creds = client.post("/api/v1/vehicles", json={"id": "av01"}, headers=admin_headers()).json()
    planned = _job(client, h, fid)
    running = _job(client, h, fid, vehicle_id="av01")
    heartbeat(client.app.state.agbot.settings, creds)  # type: ignore[attr-defined]
    r = client.post(f"/api/v1/jobs/{running['id']}/commands", json={"command": "start"}, headers=h)
    assert r.status_code == 200 and r.json()["status"] == "running"
    sha = _photographed(client, h, running["id"], seed=0)
    _photographed(client, h, planned["id"], seed=10)
    # the vehicle reports its first two legs done: its record is ahead of the job's row
    bridge = client.app.state.agbot.bridge  # type: ignore[attr-defined]
    progress = bridge.progress("av01")
    for seq in (0, 1):
        assert progress.on_done(LegDone(mission_id=progress.mission.mission_id, seq=seq, t=1.0)).ok

    def urls(job_id: str) -> dict[str, str]:
        jobs = "/api/v1/jobs/{job_id}"
        return {
            "/api/v1/health": "/api/v1/health",
            "/api/v1/metrics": "/api/v1/metrics",
            "/api/v1/users/me": "/api/v1/users/me",
            "/api/v1/fields": "/api/v1/fields",
            "/api/v1/fields/{field_id}": f"/api/v1/fields/{fid}",
            "/api/v1/fields/{field_id}/orthophoto": f"/api/v1/fields/{fid}/orthophoto",
            "/api/v1/vehicles": "/api/v1/vehicles",
            "/api/v1/jobs": "/api/v1/jobs",
            jobs: f"/api/v1/jobs/{job_id}",
            f"{jobs}/plan": f"/api/v1/jobs/{job_id}/plan",
            f"{jobs}/plan.geojson": f"/api/v1/jobs/{job_id}/plan.geojson",
            f"{jobs}/photos": f"/api/v1/jobs/{job_id}/photos",
            f"{jobs}/weedmap": f"/api/v1/jobs/{job_id}/weedmap?cell_m=2",
            f"{jobs}/weedmap.tif": f"/api/v1/jobs/{job_id}/weedmap.tif",
            f"{jobs}/weedmap.isoxml.zip": f"/api/v1/jobs/{job_id}/weedmap.isoxml.zip",
            "/api/v1/photos/{sha256}": f"/api/v1/photos/{sha}",
            "/api/v1/photos/{sha256}/thumbnail": f"/api/v1/photos/{sha}/thumbnail",
            "/api/v1/basemap": "/api/v1/basemap",
            # no rehearser given to this base: a 503 that writes nothing
            f"{jobs}/rehearsal": f"/api/v1/jobs/{job_id}/rehearsal",
            f"{jobs}/rehearsal.png": f"/api/v1/jobs/{job_id}/rehearsal.png",
            # no tiles given: a 404 that reads nothing
            "/api/v1/tiles/{z}/{x}/{y}": "/api/v1/tiles/1/0/0",
        }

    stream = "/api/v1/jobs/{job_id}/events"
    assert set(urls("")) | {stream} == _gets(client), "a GET route this test does not call"
    del writes[:]
    for job in (planned, running):
        for route, url in urls(job["id"]).items():
            r = client.get(url, headers=h)
            # the field has no orthophoto, the base no tiles: 404s (reading no database either)
            missing = route.endswith(("orthophoto", "{y}"))
            admins_only = route == "/api/v1/metrics"  # a farmer's read refused, writing nothing
            unavailable = "/rehearsal" in route
            expected = 404 if missing else 403 if admins_only else 503 if unavailable else 200
            assert r.status_code == expected, (
                url,
                r.text,
            )
        status, first = _first_event(client, f"/api/v1/jobs/{job['id']}/events", h)
        assert (status, first) == (200, "event: progress")
    got = client.get(f"/api/v1/jobs/{running['id']}", headers=h).json()
    listed = {j["id"]: j for j in client.get("/api/v1/jobs", headers=h).json()}
    vehicles = client.get("/api/v1/vehicles", headers=h).json()
    assert writes == []
    # what the vehicle's record says, though no read stored it
    assert (got["status"], got["legs_done"]) == ("running", 2)
    assert listed[running["id"]] == got and listed[planned["id"]]["legs_done"] == 0
    assert vehicles[0]["job_id"] == running["id"]
    # the listener sees a route's writes: a command writes the job
    assert (
        client.post(
            f"/api/v1/jobs/{running['id']}/commands", json={"command": "pause"}, headers=h
        ).json()["status"]
        == "paused"
    )
    assert any(w.lstrip().upper().startswith("UPDATE JOBS") for w in writes), writes
