"""Fields: GeoJSON in, a Feature with its area out; files imported; bad input a 422 that
names the field at fault; nothing lost on a refused delete."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from tests.helpers.api import DLAT, DLON, LAT0, LON0, farmer, rectangle

FIELDS = Path(__file__).resolve().parents[2] / "data" / "fields"


def test_a_field_is_stored_and_served_as_a_feature_with_its_area(client: TestClient) -> None:
    h = farmer(client)
    r = client.post("/api/v1/fields", json={"name": "north", "boundary": rectangle()}, headers=h)
    assert r.status_code == 201, r.text
    f = r.json()
    assert f["type"] == "Feature" and f["geometry"]["type"] == "Polygon"
    assert f["properties"]["area_m2"] == pytest.approx(2400.0, rel=0.01)  # 40 x 60 m
    # sowing directions are true bearings: the map needs no grid north
    assert "grid_north_deg" not in f["properties"]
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

    from tests.helpers.taskdata import pfd, taskdata, zones

    h = farmer(client)
    z = zones()
    ring = Polygon(z["border"].exterior.coords, [z["zone3"].exterior.coords])
    a, b = z["border"].exterior.coords[0], z["border"].exterior.coords[1]
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("TASKDATA/TASKDATA.XML", taskdata(pfd("Schlag 7", ring, ab=(a, b))))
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


def test_a_field_is_renamed_and_redrawn_until_a_job_is_planned_on_it(client: TestClient) -> None:
    h = farmer(client)
    f = client.post("/api/v1/fields", json={"name": "a", "boundary": rectangle()}, headers=h).json()
    url = f"/api/v1/fields/{f['id']}"
    r = client.patch(url, json={"name": "b", "boundary": rectangle(0.5, 1.0)}, headers=h)
    assert r.status_code == 200, r.text
    assert r.json()["properties"]["name"] == "b"
    assert r.json()["properties"]["area_m2"] == pytest.approx(1200.0, rel=0.01)
    # a bad boundary is refused by name and changes nothing
    line = {"type": "LineString", "coordinates": [[LON0, LAT0], [LON0 + DLON, LAT0]]}
    bad = client.patch(url, json={"boundary": line}, headers=h)
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"][:2] == ["body", "boundary"]
    assert client.get(url, headers=h).json() == r.json()
    job = {"field_id": f["id"], "row_spacing": 0.5, "sowing_direction_deg": 0.0}
    assert client.post("/api/v1/jobs", json=job, headers=h).status_code == 201
    # the job's plan is on this boundary: it cannot move now, the name can
    moved = client.patch(url, json={"boundary": rectangle()}, headers=h)
    assert moved.status_code == 409
    assert client.patch(url, json={"name": "c"}, headers=h).json()["properties"]["name"] == "c"
    assert client.get(url, headers=h).json()["properties"]["area_m2"] == pytest.approx(
        1200, rel=0.01
    )
    assert client.patch("/api/v1/fields/nope", json={"name": "x"}, headers=h).status_code == 404


def _geotiff(crs: str | None, bands: int = 3) -> bytes:
    """A 200 x 120 px image over the test rectangle (40 x 60 m) in UTM 31N, 0.5 m pixels."""
    import numpy as np
    import rasterio
    from pyproj import Transformer
    from rasterio.io import MemoryFile
    from rasterio.transform import from_origin

    e, n = Transformer.from_crs("EPSG:4326", "EPSG:32631", always_xy=True).transform(
        LON0, LAT0 + DLAT
    )
    img = np.zeros((bands, 120, 200), dtype=np.uint8)
    img[0] = np.linspace(0, 255, 200, dtype=np.uint8)[None, :]  # red grows eastwards
    with MemoryFile() as mem:
        with mem.open(
            driver="GTiff", width=200, height=120, count=bands, dtype="uint8",
            crs=rasterio.crs.CRS.from_string(crs) if crs else None,
            transform=from_origin(e - 30, n + 10, 0.5, 0.5),
        ) as ds:  # fmt: skip
            ds.write(img)
        return bytes(mem.read())


def test_an_orthophoto_is_laid_under_its_field_in_the_map_crs(client: TestClient) -> None:
    import io

    import numpy as np
    from PIL import Image

    h = farmer(client)
    f = client.post("/api/v1/fields", json={"name": "a", "boundary": rectangle()}, headers=h).json()
    url = f"/api/v1/fields/{f['id']}/orthophoto"
    assert client.get(url, headers=h).status_code == 404
    r = client.post(url, files={"file": ("o.tif", _geotiff("EPSG:32631"))}, headers=h)
    assert r.status_code == 201, r.text
    w, s, e, n = r.json()["bounds"]
    # 100 x 60 m around the field's north-west corner, in degrees
    assert w < LON0 < e and s < LAT0 + DLAT < n
    assert (e - w) * 111_320 * np.cos(np.radians(LAT0)) == pytest.approx(100, rel=0.03)
    got = client.get(f"/api/v1/fields/{f['id']}", headers=h).json()
    assert got["properties"]["orthophoto"] == {"bounds": [w, s, e, n]}
    png = client.get(url, headers=h)
    assert png.headers["content-type"] == "image/png"
    im = np.asarray(Image.open(io.BytesIO(png.content)))
    assert im.shape[2] == 4 and im[..., 3].max() == 255
    row = im[im.shape[0] // 2, :, 0].astype(int)
    inside = row[im[im.shape[0] // 2, :, 3] > 0]
    assert inside[-5:].mean() > inside[:5].mean() + 150  # still red to the east
    # not an image, no CRS, an unknown field: refused by name, the stored one kept
    for data, why in [(b"not a tiff", "GeoTIFF"), (_geotiff(None), "coordinate reference")]:
        bad = client.post(url, files={"file": ("x.tif", data)}, headers=h)
        assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["body", "file"]
        assert why in bad.json()["detail"][0]["msg"]
    assert client.get(url, headers=h).content == png.content
    nope = client.post("/api/v1/fields/nope/orthophoto", files={"file": ("o.tif", b"x")}, headers=h)
    assert nope.status_code == 404
    assert client.delete(f"/api/v1/fields/{f['id']}", headers=h).status_code == 204
    assert client.get(url, headers=h).status_code == 404
