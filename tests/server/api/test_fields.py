"""Fields: GeoJSON in, a Feature with its area out; files imported; bad input a 422 that
names the field at fault; nothing lost on a refused delete."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from .conftest import DLAT, DLON, LAT0, LON0, farmer, rectangle

FIELDS = Path(__file__).resolve().parents[2] / "data" / "fields"


def test_a_field_is_stored_and_served_as_a_feature_with_its_area(client: TestClient) -> None:
    h = farmer(client)
    r = client.post("/api/v1/fields", json={"name": "north", "boundary": rectangle()}, headers=h)
    assert r.status_code == 201, r.text
    f = r.json()
    assert f["type"] == "Feature" and f["geometry"]["type"] == "Polygon"
    assert f["properties"]["area_m2"] == pytest.approx(2400.0, rel=0.01)  # 40 x 60 m
    got = client.get(f"/api/v1/fields/{f['id']}", headers=h).json()
    assert got == f
    assert [x["id"] for x in client.get("/api/v1/fields", headers=h).json()] == [f["id"]]


def test_a_hole_is_subtracted_and_one_outside_is_refused_by_name(client: TestClient) -> None:
    h = farmer(client)
    pond = {
        "type": "Polygon",
        "coordinates": [
            [
                [LON0 + 0.4 * DLON, LAT0 + 0.4 * DLAT],
                [LON0 + 0.6 * DLON, LAT0 + 0.4 * DLAT],
                [LON0 + 0.6 * DLON, LAT0 + 0.6 * DLAT],
                [LON0 + 0.4 * DLON, LAT0 + 0.6 * DLAT],
                [LON0 + 0.4 * DLON, LAT0 + 0.4 * DLAT],
            ]
        ],
    }
    r = client.post(
        "/api/v1/fields",
        json={"name": "pond", "boundary": {"type": "Feature", "geometry": rectangle()},
              "holes": [pond]},
        headers=h,
    )  # fmt: skip
    assert r.status_code == 201, r.text
    assert r.json()["properties"]["area_m2"] == pytest.approx(2400 * 0.96, rel=0.01)
    assert len(r.json()["geometry"]["coordinates"]) == 2  # the hole is an inner ring
    far = rectangle()
    far["coordinates"][0] = [[x + 0.01, y] for x, y in far["coordinates"][0]]
    r = client.post(
        "/api/v1/fields", json={"name": "x", "boundary": rectangle(), "holes": [pond, far]},
        headers=h,
    )  # fmt: skip
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["body", "holes", 1]


@pytest.mark.parametrize(
    ("body", "loc"),
    [
        ({"name": "x", "boundary": {"type": "Point", "coordinates": [5.6, 51.9]}},
         ["body", "boundary"]),
        ({"name": "x", "boundary": {"type": "Polygon", "coordinates": "no"}}, ["body", "boundary"]),
        ({"name": "x", "boundary": rectangle(), "colour": "red"}, ["body", "colour"]),
        ({"name": "", "boundary": rectangle()}, ["body", "name"]),
        ({"boundary": rectangle()}, ["body", "name"]),
        ({"name": "x", "boundary": {"type": "Polygon", "coordinates": [[[500, 1], [501, 1],
          [501, 2], [500, 1]]]}}, ["body", "boundary"]),
    ],
)  # fmt: skip
def test_bad_fields_are_422_naming_the_field(
    client: TestClient, body: dict[str, object], loc: list[object]
) -> None:
    h = farmer(client)
    r = client.post("/api/v1/fields", json=body, headers=h)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"] == loc
    assert client.get("/api/v1/fields", headers=h).json() == []  # nothing stored


def test_files_import_as_wkt_and_geojson(client: TestClient) -> None:
    h = farmer(client)
    wkt = (FIELDS / "ee_field_103.wkt").read_bytes()
    r = client.post("/api/v1/fields/import", files={"file": ("ee_field_103.wkt", wkt)}, headers=h)
    assert r.status_code == 201, r.text
    assert r.json()["properties"]["name"] == "ee_field_103"
    assert r.json()["properties"]["source"] == "wkt" and r.json()["properties"]["area_m2"] > 1000
    zones = (FIELDS / "at_isoxml_zones.geojson").read_bytes()
    r = client.post("/api/v1/fields/import", files={"file": ("zones.geojson", zones)}, headers=h)
    # four features: which is the field must be said
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "file"]
    msg = r.json()["detail"][0]["msg"]
    assert "form field `feature`" in msg and "border" in msg
    r = client.post(
        "/api/v1/fields/import",
        files={"file": ("zones.geojson", zones)},
        data={"feature": "border", "name": "Austria"},
        headers=h,
    )
    assert r.status_code == 201, r.text
    assert r.json()["properties"]["name"] == "Austria" and r.json()["properties"]["area_m2"] > 100
    r = client.post(
        "/api/v1/fields/import", files={"file": ("junk.geojson", b"{not json")}, headers=h
    )
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "file"]


def test_taskdata_imports_with_its_inner_ring_and_ab_line(client: TestClient) -> None:
    import io
    import zipfile

    from shapely.geometry import Polygon

    from ...planner.test_taskdata import _pfd, _taskdata, _zones

    h = farmer(client)
    z = _zones()
    ring = Polygon(z["border"].exterior.coords, [z["zone3"].exterior.coords])
    a, b = z["border"].exterior.coords[0], z["border"].exterior.coords[1]
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("TASKDATA/TASKDATA.XML", _taskdata(_pfd("Schlag 7", ring, ab=(a, b))))
    r = client.post(
        "/api/v1/fields/import", files={"file": ("taskdata.zip", buf.getvalue())}, headers=h
    )
    assert r.status_code == 201, r.text
    props = r.json()["properties"]
    assert props["name"] == "Schlag 7" and props["source"] == "isoxml"
    assert len(r.json()["geometry"]["coordinates"]) == 2  # the boundary and the inner ring
    (line,) = props["ab_lines"]
    assert line["name"] == "sowing AB" and line["lon_a"] == pytest.approx(a[0])
    # the same field from GeoJSON has the same area
    g = client.post(
        "/api/v1/fields", json={"name": "g", "boundary": z["border"].__geo_interface__,
                                "holes": [z["zone3"].__geo_interface__]}, headers=h,
    ).json()  # fmt: skip
    assert props["area_m2"] == pytest.approx(g["properties"]["area_m2"], rel=1e-5)
    # a job planned along the imported AB line
    job = client.post(
        "/api/v1/jobs",
        json={"field_id": r.json()["id"], "row_spacing": 0.5, "headland_m": 4.0,
              "ab_line": {k: line[k] for k in ("lon_a", "lat_a", "lon_b", "lat_b")}},
        headers=h,
    )  # fmt: skip
    assert job.status_code == 201, job.text
    bad = client.post(
        "/api/v1/fields/import",
        files={"file": ("t.xml", b"<ISO11783_TaskData><PFD A='P'/></ISO11783_TaskData>")},
        headers=h,
    )
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["body", "file"]
    assert "no partfield (PFD) with a boundary" in bad.json()["detail"][0]["msg"]


def test_an_upload_over_the_limit_is_413(client: TestClient) -> None:
    h = farmer(client)
    big = b" " * (21 * 1024 * 1024)
    r = client.post("/api/v1/fields/import", files={"file": ("big.wkt", big)}, headers=h)
    assert r.status_code == 413


def test_delete_and_unknown_ids(client: TestClient) -> None:
    h = farmer(client)
    f = client.post("/api/v1/fields", json={"name": "a", "boundary": rectangle()}, headers=h).json()
    assert client.delete(f"/api/v1/fields/{f['id']}", headers=h).status_code == 204
    assert client.get(f"/api/v1/fields/{f['id']}", headers=h).status_code == 404
    assert client.delete(f"/api/v1/fields/{f['id']}", headers=h).status_code == 404
