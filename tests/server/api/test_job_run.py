"""A job from the REST API to a simulated vehicle and back: started over the API, its mission
served by the server's own bridge on its embedded router, watched as Server-Sent Events,
done when the vehicle is, its photos served with thumbnails."""

from __future__ import annotations

import hashlib
import io
import json
import threading
import time
from typing import Any

from fastapi.testclient import TestClient
from PIL import Image

from protocol.mission import Mission
from tests.helpers.api import (
    admin_headers,
    farmer,
    heartbeat,
    rectangle,
    sim_vehicle,
    small_job,
    wait_done,
)


def test_a_started_job_is_driven_and_recorded_done(client: TestClient, tmp_path: Any) -> None:
    h = farmer(client)
    settings = client.app.state.agbot.settings  # type: ignore[attr-defined]
    fid = client.post(
        "/api/v1/fields", json={"name": "small", "boundary": rectangle(0.4, 0.4)}, headers=h
    ).json()["id"]
    creds = client.post("/api/v1/vehicles", json={"id": "av01"}, headers=admin_headers()).json()
    assert creds["zenoh_user"] == "av01" and creds["zenoh_active"]
    job = client.post("/api/v1/jobs", json=small_job(fid, "av01"), headers=h).json()
    mission = Mission.model_validate(client.get(f"/api/v1/jobs/{job['id']}/plan", headers=h).json())
    early = client.get(f"/api/v1/jobs/{job['id']}/weedmap", headers=h)
    assert early.status_code == 409  # no photos yet
    heartbeat(settings, creds)
    r = client.post(f"/api/v1/jobs/{job['id']}/commands", json={"command": "start"}, headers=h)
    assert r.status_code == 200 and r.json()["status"] == "running"

    vehicle = sim_vehicle(settings, creds, mission, tmp_path / "agent.json")
    agent = vehicle.agent
    result: dict[str, bool] = {}
    sse: list[tuple[str, dict[str, Any]]] = []

    def watch() -> None:
        url = f"/api/v1/jobs/{job['id']}/events?access_token={h['Authorization'].split()[1]}"
        with client.stream("GET", url) as r:
            assert r.headers["content-type"].startswith("text/event-stream")
            kind = ""
            for line in r.iter_lines():
                if line.startswith("event: "):
                    kind = line[7:]
                elif line.startswith("data: "):
                    sse.append((kind, json.loads(line[6:])))

    watcher = threading.Thread(target=watch)
    watcher.start()
    th = threading.Thread(target=lambda: result.setdefault("done", agent.run()))
    th.start()
    try:
        th.join(120)
        assert result.get("done") is True
        got = wait_done(client, h, job["id"])
        assert len(agent.photos) == mission.stats.samples > 0
        deadline = time.time() + 5
        while time.time() < deadline:
            vehicles = client.get("/api/v1/vehicles", headers=h).json()
            if vehicles[0]["mode"] == "done":
                break
            time.sleep(0.1)
        assert vehicles[0]["id"] == "av01" and vehicles[0]["mode"] == "done", vehicles
        # the event stream: telemetry as it came, progress leg by leg, ended on done
        watcher.join(15)
        assert not watcher.is_alive()
        progress = [d for k, d in sse if k == "progress"]
        assert progress[0]["status"] == "running" and progress[-1]["status"] == "done"
        done = [p["legs_done"] for p in progress]
        assert done == sorted(done) and done[-1] == got["legs_total"]
        assert sum(k == "telemetry" for k, _ in sse) > 10
        # the photos, each with its sample, pose and a thumbnail
        photos = client.get(f"/api/v1/jobs/{job['id']}/photos", headers=h).json()
        assert {p["sample_id"] for p in photos} == {
            w.id for w in mission.waypoints if w.kind == "sample"
        }
        one = client.get(photos[0]["url"], headers=h)
        assert one.status_code == 200 and one.headers["content-type"] == "image/png"
        assert hashlib.sha256(one.content).hexdigest() == photos[0]["sha256"]
        thumb = client.get(photos[0]["thumbnail_url"], headers=h)
        assert thumb.status_code == 200 and max(Image.open(io.BytesIO(thumb.content)).size) <= 256
        assert client.get(photos[0]["url"]).status_code == 401
        assert all(0.0 <= p["analysis"]["weed_cover_pct"] < 100.0 for p in photos)
        # the weed map over the field from them: cells of 2 m with cover and uncertainty
        wm = client.get(f"/api/v1/jobs/{job['id']}/weedmap?cell_m=2", headers=h)
        assert wm.status_code == 200, wm.text
        cells = wm.json()["features"]
        assert wm.json()["properties"]["samples"] == len(photos) and len(cells) > 20
        props = cells[0]["properties"]
        assert set(props) == {"cover_pct", "uncertainty_pct", "nearest_sample_m"}
        assert "weed" in props["cover_pct"]
        tif = client.get(f"/api/v1/jobs/{job['id']}/weedmap.tif", headers=h)
        assert tif.status_code == 200 and tif.content[:4] in (b"II*\x00", b"MM\x00*")
        iso = client.get(f"/api/v1/jobs/{job['id']}/weedmap.isoxml.zip?rate_l_ha=120", headers=h)
        assert iso.status_code == 200 and iso.content[:2] == b"PK"
        assert "attachment" in iso.headers["content-disposition"]
        bad = client.get(f"/api/v1/jobs/{job['id']}/weedmap?cell_m=0", headers=h)
        assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["query", "cell_m"]
        assert client.get("/api/v1/photos/" + "0" * 64, headers=h).status_code == 404
        assert client.get("/api/v1/photos/../../etc/passwd", headers=h).status_code == 404
    finally:
        vehicle.close()
