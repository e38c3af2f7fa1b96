"""POST/GET /jobs/{id}/rehearsal with the real rehearser (`agbot rehearse` in a worker
process): 202 and its progress, the summary and GeoJSON once done, 503 with Retry-After
when full, 404 and 409 where they belong; on SQLite and PostgreSQL."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from typing import Any

from fastapi.testclient import TestClient

from agbot.rehearser import SubprocessRehearser
from server.app import create_app
from server.core.config import Settings
from tests.helpers.api import farmer, rectangle

JOB = {"row_spacing": 0.5, "sowing_direction_deg": 0.0, "headland_m": 4.0,
       "sampling": {"spacing_m": 8.0, "every_lanes": 8}}  # fmt: skip
KEYS = {"duration_s": float, "distance_m": float, "energy_wh": float, "battery_used_pct": float,
        "legs": int, "legs_failed": list, "samples_total": int, "samples_reached": int,
        "lane_error_rms_m": float, "lane_error_p95_m": float, "max_off_path_m": float,
        "wheel_crossings": int, "planned_duration_s": float, "wall_s": float}  # fmt: skip


def _job(c: TestClient, h: dict[str, str], size: float) -> dict[str, Any]:
    r = c.post("/api/v1/fields", json={"name": f"f{size}", "boundary": rectangle(size, size)},
               headers=h)  # fmt: skip
    assert r.status_code == 201, r.text
    r = c.post("/api/v1/jobs", json={**JOB, "field_id": r.json()["id"]}, headers=h)
    assert r.status_code == 201, r.text
    return dict(r.json())


def _wait(c: TestClient, h: dict[str, str], job_id: str, limit_s: float = 240.0) -> Any:
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        r = c.get(f"/api/v1/jobs/{job_id}/rehearsal", headers=h)
        assert r.status_code == 200, r.text
        if r.json()["state"] in ("done", "failed"):
            return r.json()
        time.sleep(0.3)
    raise AssertionError(f"the rehearsal of {job_id} did not end in {limit_s} s")


def _rehearsal_events(c: TestClient, h: dict[str, str], job_id: str) -> list[dict[str, Any]]:
    """The job's event stream's `rehearsal` events until the rehearsal ends."""
    seen: list[dict[str, Any]] = []
    with c.stream("GET", f"/api/v1/jobs/{job_id}/events", headers=h) as r:
        kind = ""
        for line in r.iter_lines():
            if line.startswith("event: "):
                kind = line[7:]
            elif line.startswith("data: ") and kind == "rehearsal":
                seen.append(json.loads(line[6:]))
                if seen[-1]["state"] in ("done", "failed"):
                    break
    return seen


def test_a_planned_job_is_rehearsed_and_a_full_queue_answers_503(
    settings_for: Callable[..., Settings],
) -> None:
    settings = settings_for(rehearsals_running=1, rehearsals_queued=0)
    with TestClient(create_app(settings, rehearser=SubprocessRehearser())) as c:
        h = farmer(c)
        job, other = _job(c, h, 0.5), _job(c, h, 0.4)
        assert c.get(f"/api/v1/jobs/{job['id']}/rehearsal", headers=h).status_code == 404
        assert c.post("/api/v1/jobs/nope/rehearsal", headers=h).status_code == 404
        assert c.get("/api/v1/jobs/nope/rehearsal", headers=h).status_code == 404
        r = c.post(f"/api/v1/jobs/{job['id']}/rehearsal", headers=h)
        assert r.status_code == 202, r.text
        assert r.json()["state"] in ("queued", "running")
        assert r.json()["legs_total"] == job["legs_total"]
        # one at a time and none queued: the other job must wait, this one is under way
        busy = c.post(f"/api/v1/jobs/{other['id']}/rehearsal", headers=h)
        assert busy.status_code == 503 and int(busy.headers["Retry-After"]) > 0
        again = c.post(f"/api/v1/jobs/{job['id']}/rehearsal", headers=h)
        assert again.status_code in (409, 503)
        seen = _rehearsal_events(c, h, job["id"])
        assert seen[-1]["state"] == "done" and seen[-1]["legs_done"] == job["legs_total"]
        assert [e["legs_done"] for e in seen] == sorted(e["legs_done"] for e in seen)
        done = _wait(c, h, job["id"])
        assert done["state"] == "done", done
        s = done["summary"]
        for key, kind in KEYS.items():
            assert isinstance(s[key], kind), (key, s[key])
        assert s["legs"] == job["legs_total"] and done["legs_done"] == job["legs_total"]
        assert s["samples_total"] == job["stats"]["samples"] == s["samples_reached"]
        assert not s["legs_failed"]
        assert 0.8 < s["duration_s"] / job["stats"]["estimated_time_s"] < 1.25
        assert 0.0 < s["battery_used_pct"] < 100.0
        assert done["path"]["type"] == "FeatureCollection" and done["path"]["features"]
        assert done["damage"]["type"] == "FeatureCollection"
        png = c.get(f"/api/v1/jobs/{job['id']}/rehearsal.png", headers=h)
        assert png.status_code == 200 and png.content[:4] == b"\x89PNG"
        # the queue is free again
        assert c.post(f"/api/v1/jobs/{other['id']}/rehearsal", headers=h).status_code == 202
        assert _wait(c, h, other["id"])["state"] == "done"


def test_without_a_rehearser_the_routes_say_so(client: TestClient) -> None:
    h = farmer(client)
    job = _job(client, h, 0.5)
    r = client.post(f"/api/v1/jobs/{job['id']}/rehearsal", headers=h)
    assert r.status_code == 503 and "rehearser" in r.json()["detail"]
