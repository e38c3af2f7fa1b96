"""Jobs: planned at once with the plan's statistics, the plan and its GeoJSON, the status
machine (409 naming the current status), and everything intact across a restart."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from typing import Any

import pytest
from fastapi.testclient import TestClient

from server.app import create_app
from server.core.config import Settings
from tests.helpers.api import admin_headers, farmer, heartbeat, rectangle

JOB = {"row_spacing": 0.5, "sowing_direction_deg": 0.0, "headland_m": 4.0,
       "sampling": {"spacing_m": 10.0, "every_lanes": 4}}  # fmt: skip


def _field(c: TestClient, h: dict[str, str]) -> str:
    r = c.post("/api/v1/fields", json={"name": "f", "boundary": rectangle()}, headers=h)
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def _vehicle(c: TestClient, vid: str = "av01") -> dict[str, Any]:
    r = c.post("/api/v1/vehicles", json={"id": vid, "name": "Robot"}, headers=admin_headers())
    assert r.status_code == 201, r.text
    return dict(r.json())


def test_a_job_is_planned_at_once_with_its_statistics(client: TestClient) -> None:
    h = farmer(client)
    fid = _field(client, h)
    r = client.post("/api/v1/jobs", json={**JOB, "field_id": fid}, headers=h)
    assert r.status_code == 201, r.text
    job = r.json()
    assert job["status"] == "planned" and job["legs_total"] > 10
    st = job["stats"]
    assert st["samples"] > 0 and st["path_length_m"] > 100
    # sampling, the default: only the lanes with samples, every 4th
    assert st["mode"] == "sampling" and 0 < st["lanes_driven"] < st["lanes"] / 3
    whole = {**JOB, "field_id": fid, "mode": "coverage"}
    covered = client.post("/api/v1/jobs", json=whole, headers=h).json()["stats"]
    assert covered["mode"] == "coverage" and covered["lanes_driven"] == covered["lanes"]
    assert covered["coverage"] > 0.9 and covered["samples"] == st["samples"]
    design = {"spacing_m": 10.0, "across_m": 8.0, "pattern": "staggered"}
    staggered = {**JOB, "field_id": fid, "sampling": design}
    r = client.post("/api/v1/jobs/preview", json=staggered, headers=h)
    assert r.status_code == 200, r.text
    assert r.json()["stats"]["lanes_driven"] == st["lanes_driven"] / 2
    plan = client.get(f"/api/v1/jobs/{job['id']}/plan", headers=h).json()
    assert len(plan["legs"]) == job["legs_total"] and plan["mission_id"]
    gj = client.get(f"/api/v1/jobs/{job['id']}/plan.geojson", headers=h).json()
    assert gj["type"] == "FeatureCollection"
    kinds = {f["properties"]["kind"] for f in gj["features"]}
    assert {"lane", "sample"} <= kinds
    assert job["id"] in [j["id"] for j in client.get("/api/v1/jobs", headers=h).json()]
    listed = client.get("/api/v1/jobs?status=running", headers=h).json()
    assert listed == []


def test_the_same_plan_run_by_two_jobs_is_two_missions(client: TestClient) -> None:
    """Next week's mapping of the field is a mission of its own: its own id, so its own
    progress on the vehicle and at the base (a shared id would find it done at once)."""
    h = farmer(client)
    fid = _field(client, h)
    ids = []
    for _ in range(2):
        job = client.post("/api/v1/jobs", json={**JOB, "field_id": fid}, headers=h).json()
        plan = client.get(f"/api/v1/jobs/{job['id']}/plan", headers=h).json()
        gj = client.get(f"/api/v1/jobs/{job['id']}/plan.geojson", headers=h).json()
        assert plan["run"] == job["id"]
        assert gj["properties"]["mission_id"] == plan["mission_id"]
        ids.append(plan["mission_id"])
        legs = plan["legs"]
    assert ids[0] != ids[1] and len(legs) == job["legs_total"]


def test_bad_jobs_name_the_field_at_fault(client: TestClient) -> None:
    h = farmer(client)
    fid = _field(client, h)
    cases: list[tuple[dict[str, Any], list[Any]]] = [
        ({**JOB, "field_id": "nope"}, ["body", "field_id"]),
        ({**JOB, "field_id": fid, "row_spacing": 0.3}, ["body", "row_spacing"]),
        ({**JOB, "field_id": fid, "row_spacing": -1}, ["body", "row_spacing"]),
        ({k: v for k, v in JOB.items() if k != "sowing_direction_deg"} | {"field_id": fid},
         ["body"]),
        ({**JOB, "field_id": fid, "speed": 9}, ["body", "speed"]),
        ({**JOB, "field_id": fid, "vehicle_id": "ghost"}, ["body", "vehicle_id"]),
        ({**JOB, "field_id": fid, "sampling": {"spacing_m": 0}}, ["body", "sampling", "spacing_m"]),
        # closer than the vehicle stops: the planner says so, at its input
        ({**JOB, "field_id": fid, "sampling": {"spacing_m": 0.05}},
         ["body", "sampling", "spacing_m"]),
        ({**JOB, "field_id": fid, "sampling": {"every_lanes": 2, "across_m": 4}},
         ["body", "sampling"]),
        ({**JOB, "field_id": fid, "mode": "spraying"}, ["body", "mode"]),
        ({**JOB, "field_id": fid, "start_at": "2027-04-01T06:00:00"}, ["body"]),
        ({**JOB, "field_id": fid, "tractor": True}, ["body", "tractor"]),
    ]  # fmt: skip
    for body, loc in cases:
        r = client.post("/api/v1/jobs", json=body, headers=h)
        assert r.status_code == 422, (body, r.text)
        assert r.json()["detail"][0]["loc"][: len(loc)] == loc, (body, r.json())
    assert client.get("/api/v1/jobs", headers=h).json() == []
    assert client.get("/api/v1/jobs/nope", headers=h).status_code == 404
    # a field with jobs is not deleted under them
    client.post("/api/v1/jobs", json={**JOB, "field_id": fid}, headers=h)
    assert client.delete(f"/api/v1/fields/{fid}", headers=h).status_code == 409


def test_the_status_machine_answers_409_with_the_current_status(client: TestClient) -> None:
    h = farmer(client)
    fid = _field(client, h)
    no_vehicle = client.post("/api/v1/jobs", json={**JOB, "field_id": fid}, headers=h).json()
    r = client.post(f"/api/v1/jobs/{no_vehicle['id']}/commands", json={"command": "start"},
                    headers=h)  # fmt: skip
    assert r.status_code == 409 and r.json()["detail"]["status"] == "planned"
    creds = _vehicle(client)
    job = client.post(
        "/api/v1/jobs", json={**JOB, "field_id": fid, "vehicle_id": "av01"}, headers=h
    ).json()

    def cmd(name: str) -> Any:
        return client.post(f"/api/v1/jobs/{job['id']}/commands", json={"command": name}, headers=h)

    assert cmd("pause").status_code == 409
    # a vehicle that is not connected is not sent out: the refusal names it
    r = cmd("start")
    assert r.status_code == 409 and r.json()["detail"]["status"] == "planned"
    assert "av01 is not connected" in r.json()["detail"]["msg"]
    heartbeat(client.app.state.agbot.settings, creds)  # type: ignore[attr-defined]
    r = cmd("start")
    assert r.status_code == 200 and r.json()["status"] == "running"
    # what a UI may enable now, from the same table that checks the commands
    assert r.json()["commands"] == ["pause", "abort", "emergency_stop"]
    r = cmd("start")
    assert r.status_code == 409 and r.json()["detail"]["status"] == "running"
    # running and not stopped: nothing to resume
    assert cmd("resume").status_code == 409
    # the vehicle stopped itself (a stalled control loop): the job says so, and takes a
    # resume at once (it goes to the vehicle, whose supervisor clears the stop)
    settings = client.app.state.agbot.settings  # type: ignore[attr-defined]
    heartbeat(settings, creds, mode="stopped", reasons=("loop_stall",))
    got = client.get(f"/api/v1/jobs/{job['id']}", headers=h).json()
    assert got["stops"] == ["loop_stall"] and "resume" in got["commands"]
    bridge = client.app.state.agbot.bridge  # type: ignore[attr-defined]
    sent = len(bridge.pending_commands("av01"))
    assert cmd("resume").json()["status"] == "running"
    assert bridge.pending_commands("av01")[-1].command == "resume"
    assert len(bridge.pending_commands("av01")) == sent + 1
    heartbeat(settings, creds, mode="running")
    assert cmd("pause").json()["status"] == "paused"
    assert cmd("resume").json()["status"] == "running"
    # an emergency stop leaves the job paused until cleared and resumed
    assert cmd("emergency_stop").json()["status"] == "paused"
    assert cmd("clear_emergency_stop").json()["status"] == "paused"
    assert cmd("resume").json()["status"] == "running"
    assert cmd("clear_emergency_stop").status_code == 409  # running: nothing to clear
    # the vehicle is busy: another job cannot start on it
    other = client.post(
        "/api/v1/jobs", json={**JOB, "field_id": fid, "vehicle_id": "av01"}, headers=h
    ).json()
    r = client.post(f"/api/v1/jobs/{other['id']}/commands", json={"command": "start"}, headers=h)
    assert r.status_code == 409 and "av01" in r.json()["detail"]["msg"]
    # a running job is neither deleted nor its field: each refusal says why
    r = client.delete(f"/api/v1/jobs/{job['id']}", headers=h)
    assert r.status_code == 409 and "abort it" in r.json()["detail"]["msg"]
    r = client.delete(f"/api/v1/fields/{fid}", headers=h)
    assert r.status_code == 409 and "running on it" in r.json()["detail"]
    assert cmd("abort").json()["status"] == "aborted"
    assert cmd("resume").status_code == 409
    bad = client.post(f"/api/v1/jobs/{job['id']}/commands", json={"command": "fly"}, headers=h)
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["body", "command"]


def test_vehicles_get_their_credentials_once_and_show_live_state(client: TestClient) -> None:
    h = farmer(client)
    v = _vehicle(client)
    assert v["zenoh_user"] == "av01" and len(v["zenoh_password"]) >= 24
    listed = client.get("/api/v1/vehicles", headers=h).json()
    assert listed == [{"id": "av01", "name": "Robot", "connected": False, "mode": None,
                       "pose": None, "battery": None, "last_seen": None, "job_id": None,
                       "job_name": None}]  # fmt: skip
    assert "zenoh_password" not in str(listed)
    # the command to attach it, with its own credentials and this base's router
    cmd = v["agent_command"]
    settings = client.app.state.agbot.settings  # type: ignore[attr-defined]
    assert cmd.startswith(f"AGBOT_ZENOH_PASSWORD={v['zenoh_password']} agbot agent ")
    assert f"--connect {settings.zenoh_listen[0]} --farm farm --vehicle av01" in cmd
    heartbeat(settings, v)
    seen = client.get("/api/v1/vehicles", headers=h).json()[0]
    assert seen["connected"] is True and seen["last_seen"] is not None
    r = client.post("/api/v1/vehicles", json={"id": "av01"}, headers=admin_headers())
    assert r.status_code == 409
    r = client.post("/api/v1/vehicles", json={"id": "Bad/Id"}, headers=admin_headers())
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "id"]
    assert client.post("/api/v1/vehicles", json={"id": "av02"}, headers=h).status_code == 403


def test_jobs_and_fields_survive_a_restart(settings_for: Callable[..., Settings]) -> None:
    s = settings_for()
    with TestClient(create_app(s)) as c:
        h = farmer(c)
        fid = _field(c, h)
        job = c.post("/api/v1/jobs", json={**JOB, "field_id": fid}, headers=h).json()
        plan = c.get(f"/api/v1/jobs/{job['id']}/plan", headers=h).json()
    with TestClient(create_app(s)) as c:
        again = c.get(f"/api/v1/jobs/{job['id']}", headers=h).json()
        assert again == job
        assert c.get(f"/api/v1/jobs/{job['id']}/plan", headers=h).json() == plan


def test_a_preview_is_the_plan_a_job_gets_and_nothing_is_stored(client: TestClient) -> None:
    h = farmer(client)
    fid = _field(client, h)
    r = client.post("/api/v1/jobs/preview", json={**JOB, "field_id": fid}, headers=h)
    assert r.status_code == 200, r.text
    p = r.json()
    assert client.get("/api/v1/jobs", headers=h).json() == []
    job = client.post("/api/v1/jobs", json={**JOB, "field_id": fid}, headers=h).json()
    stored = client.get(f"/api/v1/jobs/{job['id']}/plan.geojson", headers=h).json()
    # the same plan: only the mission's id differs (a job's names its run)
    assert p["stats"] == job["stats"]
    kinds = [f["properties"]["kind"] for f in p["plan"]["features"]]
    assert kinds == [f["properties"]["kind"] for f in stored["features"]]
    assert "sample" in kinds and "lane" in kinds
    bad = client.post(
        "/api/v1/jobs/preview", json={**JOB, "field_id": fid, "headland_m": 500}, headers=h
    )
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["body", "headland_m"]


def test_jobs_have_names_and_are_renamed_and_deleted(client: TestClient) -> None:
    h = farmer(client)
    fid = _field(client, h)
    first = client.post("/api/v1/jobs", json={**JOB, "field_id": fid}, headers=h).json()
    second = client.post(
        "/api/v1/jobs", json={**JOB, "field_id": fid, "name": "spring survey"}, headers=h
    ).json()
    assert first["name"] == "f #1" and second["name"] == "spring survey"
    r = client.patch(f"/api/v1/jobs/{first['id']}", json={"name": "early"}, headers=h)
    assert r.status_code == 200 and r.json()["name"] == "early"
    assert client.get(f"/api/v1/jobs/{first['id']}", headers=h).json()["name"] == "early"
    r = client.patch(f"/api/v1/jobs/{first['id']}", json={"name": ""}, headers=h)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "name"]
    assert client.delete(f"/api/v1/jobs/{first['id']}", headers=h).status_code == 204
    assert client.get(f"/api/v1/jobs/{first['id']}", headers=h).status_code == 404
    assert client.delete(f"/api/v1/jobs/{first['id']}", headers=h).status_code == 404
    assert [j["name"] for j in client.get("/api/v1/jobs", headers=h).json()] == ["spring survey"]
    # the summary before a start: the energy from the vehicle parameters' battery
    st = second["stats"]
    assert st["energy_wh"] > 0 and 0 < st["battery_pct"] < 100 and st["battery_ok"] is True
    from protocol.vehicle import VehicleParams

    p = VehicleParams()
    want = p.mission_energy_wh(st["path_length_m"], st["estimated_time_s"])
    assert abs(st["energy_wh"] - want) < 0.1
    assert abs(st["battery_pct"] - 100 * want / p.battery_wh) < 0.1
    assert st["usable_wh"] == pytest.approx(p.usable_wh, abs=0.1)  # what the UI warns against


def test_field_names_are_unique_in_the_farm(client: TestClient) -> None:
    h = farmer(client)
    fid = _field(client, h)
    r = client.post("/api/v1/fields", json={"name": "f", "boundary": rectangle(0.5)}, headers=h)
    assert r.status_code == 409 and "'f' exists" in r.json()["detail"]
    other = client.post(
        "/api/v1/fields", json={"name": "g", "boundary": rectangle(0.5)}, headers=h
    ).json()
    r = client.patch(f"/api/v1/fields/{other['id']}", json={"name": "f"}, headers=h)
    assert r.status_code == 409
    # renaming a field to its own name is no clash
    assert client.patch(f"/api/v1/fields/{fid}", json={"name": "f"}, headers=h).status_code == 200
    # an import named by its file gets the first free number
    files = {"file": ("f.geojson", json.dumps(rectangle(0.3)).encode())}
    r = client.post("/api/v1/fields/import", files=files, headers=h)
    assert r.status_code == 201 and r.json()["properties"]["name"] == "f (2)"
    r = client.post("/api/v1/fields/import", files=files, data={"name": "g"}, headers=h)
    assert r.status_code == 409
    names = sorted(f["properties"]["name"] for f in client.get("/api/v1/fields", headers=h).json())
    assert names == ["f", "f (2)", "g"]


def test_a_running_vehicle_that_goes_silent_is_an_alert(
    settings_for: Callable[..., Settings],
) -> None:
    s = settings_for(telemetry_lost_s=0.5)
    with TestClient(create_app(s)) as c:
        h = farmer(c)
        fid = _field(c, h)
        creds = _vehicle(c)
        job = c.post(
            "/api/v1/jobs", json={**JOB, "field_id": fid, "vehicle_id": "av01"}, headers=h
        ).json()
        heartbeat(s, creds)
        r = c.post(f"/api/v1/jobs/{job['id']}/commands", json={"command": "start"}, headers=h)
        assert r.status_code == 200
        t0 = time.monotonic()
        with c.stream("GET", f"/api/v1/jobs/{job['id']}/events", headers=h) as r:
            kind = ""
            for line in r.iter_lines():
                if line.startswith("event: "):
                    kind = line[7:]
                elif line.startswith("data: ") and kind == "alert":
                    alert = json.loads(line[6:])
                    break
        waited = time.monotonic() - t0
        assert alert["kind"] == "telemetry_lost" and "no telemetry from av01" in alert["detail"]
        assert 0.5 <= waited < 5.0
