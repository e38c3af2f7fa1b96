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
