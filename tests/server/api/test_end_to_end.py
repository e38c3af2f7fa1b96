"""End to end through the API on at_isoxml_zones ("border" minus "zone3", 1.3 ha): the field
and the job made by a farmer's calls, the job run by the simulated vehicle over the embedded
router with its own credentials, its photos analysed, and the weed map served in all three
formats: the GeoTIFF read back with rasterio, the TaskData with the isoxml reader (PyPI)."""

from __future__ import annotations

import io
import json
import threading
import time
import zipfile
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from protocol.mission import Mission
from tests.helpers.api import admin_headers, farmer, heartbeat, sim_vehicle, wait_done

FIELDS = Path(__file__).resolve().parents[2] / "data" / "fields"


@pytest.mark.slow
def test_at_isoxml_zones_from_the_api_to_the_sprayer(client: TestClient, tmp_path: Path) -> None:
    h = farmer(client)
    settings = client.app.state.agbot.settings  # type: ignore[attr-defined]
    zones = {
        f["properties"]["name"]: f["geometry"]
        for f in json.loads((FIELDS / "at_isoxml_zones.geojson").read_text())["features"]
    }
    r = client.post(
        "/api/v1/fields",
        json={"name": "at_isoxml_zones", "boundary": zones["border"], "holes": [zones["zone3"]]},
        headers=h,
    )
    assert r.status_code == 201, r.text
    field = r.json()
    assert field["properties"]["holes"] == 1 and field["properties"]["area_ha"] > 1.0
    creds = client.post("/api/v1/vehicles", json={"id": "av01"}, headers=admin_headers()).json()
    r = client.post(
        "/api/v1/jobs",
        json={"field_id": field["id"], "row_spacing": 0.5, "sowing_direction_deg": 0.0,
              "headland_m": 4.0, "sampling": {"spacing_m": 40.0, "every_lanes": 12},
              "speed": 2.0, "vehicle_id": "av01"},
        headers=h,
    )  # fmt: skip
    assert r.status_code == 201, r.text
    job = r.json()
    mission = Mission.model_validate(client.get(f"/api/v1/jobs/{job['id']}/plan", headers=h).json())
    assert mission.stats.samples >= 15
    heartbeat(settings, creds)
    r = client.post(f"/api/v1/jobs/{job['id']}/commands", json={"command": "start"}, headers=h)
    assert r.status_code == 200, r.text

    vehicle = sim_vehicle(settings, creds, mission, tmp_path / "agent.json")
    agent, platform = vehicle.agent, vehicle.platform
    result: dict[str, bool] = {}
    th = threading.Thread(target=lambda: result.setdefault("done", agent.run()))
    t0 = time.perf_counter()
    th.start()
    try:
        th.join(900)
        assert result.get("done") is True, agent.events[-5:]
        wall = time.perf_counter() - t0
        wait_done(client, h, job["id"])
        photos = client.get(f"/api/v1/jobs/{job['id']}/photos", headers=h).json()
        assert len(photos) == mission.stats.samples
        assert all(p["analysis"] is not None and p["source"] == "vehicle" for p in photos)
        print(f"\n{mission.stats.path_length_m:.0f} m, {platform.time:.0f} simulated s "
              f"in {wall:.0f} s wall, {len(photos)} photos")  # fmt: skip

        gj = client.get(f"/api/v1/jobs/{job['id']}/weedmap", headers=h).json()
        assert gj["properties"]["samples"] == len(photos) and len(gj["features"]) > 1000
        tif = client.get(f"/api/v1/jobs/{job['id']}/weedmap.tif", headers=h)
        assert tif.status_code == 200 and tif.headers["content-type"] == "image/tiff"
        from rasterio.io import MemoryFile

        with MemoryFile(tif.content) as mem, mem.open() as ds:
            assert ds.crs is not None and ds.crs.to_epsg() // 100 in (326, 327)  # UTM
            band = ds.read(1, masked=True)
            assert band.count() > 1000 and float(band.max()) <= 100.0

        iso = client.get(f"/api/v1/jobs/{job['id']}/weedmap.isoxml.zip", headers=h)
        assert iso.status_code == 200
        with zipfile.ZipFile(io.BytesIO(iso.content)) as z:
            z.extractall(tmp_path / "iso")
        from isoxml.util.isoxml_io import isoxml_from_path

        task_data, bins = isoxml_from_path(tmp_path / "iso" / "TASKDATA")
        assert len(task_data.partfields) == 1 and len(task_data.tasks) == 1
        grid = task_data.tasks[0].grids[0]
        assert grid.type.name == "GridType2" and grid.filename in bins
        cells = (grid.maximum_column) * (grid.maximum_row)
        assert len(bins[grid.filename]) == 4 * cells  # one 32-bit value per cell
        # the partfield keeps the zone cut out of it
        assert len(task_data.partfields[0].polygons) >= 1
    finally:
        vehicle.close()
