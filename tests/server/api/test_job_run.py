"""A job from the REST API to a simulated vehicle and back: started over the API, its mission
served by the server's own bridge on its embedded router, done when the vehicle is."""

from __future__ import annotations

import threading
import time
from typing import Any

from fastapi.testclient import TestClient

from agbot.agent import resume_point
from protocol.keys import VehicleKeys
from protocol.mission import Mission
from protocol.transport import ZenohEndpoints
from server.zenoh_session import open_session
from vehicle_agent.link.mission_client import MissionClient
from vehicle_agent.link.zenoh_link import AgentLink
from vehicle_agent.platforms.sim import SimPlatform, world_for
from vehicle_agent.runner import MissionAgent

from .conftest import admin_headers, farmer, rectangle


def test_a_started_job_is_driven_and_recorded_done(client: TestClient, tmp_path: Any) -> None:
    h = farmer(client)
    settings = client.app.state.agbot.settings  # type: ignore[attr-defined]
    fid = client.post(
        "/api/v1/fields", json={"name": "small", "boundary": rectangle(0.4, 0.4)}, headers=h
    ).json()["id"]
    client.post("/api/v1/vehicles", json={"id": "av01"}, headers=admin_headers())
    job = client.post(
        "/api/v1/jobs",
        json={"field_id": fid, "row_spacing": 0.5, "sowing_direction_deg": 0.0,
              "headland_m": 3.0, "sampling": {"spacing_m": 6.0, "every_lanes": 2},
              "vehicle_id": "av01"},
        headers=h,
    ).json()  # fmt: skip
    mission = Mission.model_validate(client.get(f"/api/v1/jobs/{job['id']}/plan", headers=h).json())
    r = client.post(f"/api/v1/jobs/{job['id']}/commands", json={"command": "start"}, headers=h)
    assert r.status_code == 200 and r.json()["status"] == "running"

    session = open_session(ZenohEndpoints(mode="client", connect=settings.zenoh_listen))
    mc = MissionClient.open(mission.mission_id, tmp_path / "agent.json")
    nxt, start = resume_point(mission, mc)
    platform = SimPlatform(
        mission.legs[nxt],
        start=start,
        world=world_for(mission.legs, row_spacing=0.5, track=1.0),
    )
    link = AgentLink(session, VehicleKeys(settings.farm, "av01"), clock=lambda: platform.time)
    agent = MissionAgent(link, mc, platform, geofence=mission.geofence)
    result: dict[str, bool] = {}
    th = threading.Thread(target=lambda: result.setdefault("done", agent.run()))
    th.start()
    try:
        th.join(120)
        assert result.get("done") is True
        deadline = time.time() + 10  # the supervisor syncs the job within a second or so
        got: dict[str, Any] = {}
        while time.time() < deadline:
            got = client.get(f"/api/v1/jobs/{job['id']}", headers=h).json()
            if got["status"] == "done":
                break
            time.sleep(0.2)
        assert got["status"] == "done" and got["legs_done"] == got["legs_total"]
        assert len(agent.photos) == mission.stats.samples > 0
        deadline = time.time() + 5
        while time.time() < deadline:
            vehicles = client.get("/api/v1/vehicles", headers=h).json()
            if vehicles[0]["mode"] == "done":
                break
            time.sleep(0.1)
        assert vehicles[0]["id"] == "av01" and vehicles[0]["mode"] == "done"
    finally:
        link.close()
        session.close()
