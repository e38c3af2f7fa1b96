"""Bad input for the base station's REST API, as issue 15 found it: each case a request that
must be answered 4xx (the field at fault named in the answer), never 5xx, storing nothing.

Shared by tests/server/api/test_bad_input.py (both databases) and bench/bad_input.py.
"""

from __future__ import annotations

import functools
import io
import json
import struct
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fastapi.testclient import TestClient

# a 40 x 60 m rectangle near Wageningen, in WGS84 (as tests/server/api/conftest.py)
LON0, LAT0 = 5.6650, 51.9850
DLON, DLAT = 40 / (111_320 * 0.6157), 60 / 111_320
NAN = float("nan")


def ring(lon: float = LON0, lat: float = LAT0, w: float = DLON, h: float = DLAT) -> list[Any]:
    return [[lon, lat], [lon + w, lat], [lon + w, lat + h], [lon, lat + h], [lon, lat]]


def polygon(r: list[Any] | None = None) -> dict[str, Any]:
    return {"type": "Polygon", "coordinates": [r if r is not None else ring()]}


@dataclass
class World:
    """What the cases refer to: a field and a planned job with sample points."""

    field_id: str
    job_id: str
    sample_id: str
    tmp: Path


@dataclass(frozen=True)
class Case:
    """A request (`method`, `path` and the TestClient's keyword arguments, made from the
    world) and a word its answer must name (the field at fault)."""

    name: str
    method: str
    path: Callable[[World], str]
    kwargs: Callable[[World], dict[str, Any]] = lambda w: {}
    names: str = ""  # a word the answer names (the field, or what is wrong)
    statuses: tuple[int, ...] = (404, 413, 415, 422)
    extra: dict[str, Any] = field(default_factory=dict)


def raw_json(obj: Any) -> dict[str, Any]:
    """A body as Python's json writes it: NaN and huge integers as they are."""
    return {
        "content": json.dumps(obj, allow_nan=True).encode(),
        "headers": {"Content-Type": "application/json"},
    }


def job_body(w: World, **changes: Any) -> dict[str, Any]:
    body = {"field_id": w.field_id, "row_spacing": 0.5, "sowing_direction_deg": 0.0,
            "sampling": {"spacing_m": 10.0, "every_lanes": 4}}  # fmt: skip
    body.update(changes)
    return raw_json(body)


def field_body(**changes: Any) -> dict[str, Any]:
    body: dict[str, Any] = {"name": "bad", "boundary": polygon()}
    body.update(changes)
    return raw_json(body)


def upload(filename: str, data: bytes, **form: str) -> dict[str, Any]:
    return {"files": {"file": (filename, data, "application/octet-stream")}, "data": form}


def png_header(width: int, height: int) -> bytes:
    """A PNG's signature and IHDR claiming `width` x `height` (RGB), a few rows of data: what
    a header check must refuse before any decoding."""

    def chunk(kind: bytes, body: bytes) -> bytes:
        crc = zlib.crc32(kind + body) & 0xFFFFFFFF
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", crc)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    rows = zlib.compress(b"\x00" + b"\x00" * 3 * width)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", rows) + chunk(b"IEND", b"")


@functools.cache
def zip_bomb(members: int = 130, member_mb: int = 2) -> bytes:
    """A TaskData zip of many members, each highly compressible: small on the wire, large
    unpacked (the limits count members and the total)."""
    buf = io.BytesIO()
    block = b" " * (1024 * 1024)
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as z:
        for i in range(members):
            with z.open(f"TASKDATA/PFD{i:05d}.XML", "w", force_zip64=True) as f:
                for _ in range(member_mb):
                    f.write(block)
    return buf.getvalue()


def geotiff(path: Path, **profile: Any) -> bytes:
    """A GeoTIFF written by rasterio with `profile` over a UTM default (no pixels written
    unless `data` is given): a sparse file stays small whatever its size."""
    import numpy as np
    import rasterio
    from rasterio.transform import from_origin

    data = profile.pop("data", None)
    base: dict[str, Any] = {"driver": "GTiff", "width": 64, "height": 64, "count": 1,
                            "dtype": "uint8", "crs": "EPSG:32631",
                            "transform": from_origin(680000, 5760000, 1.0, 1.0)}  # fmt: skip
    base.update(profile)
    with rasterio.open(path, "w", **base) as ds:
        if data is not None:
            ds.write(np.asarray(data))
    return path.read_bytes()


def sparse_huge(w: World) -> bytes:
    return geotiff(
        w.tmp / "huge.tif", width=60000, height=60000, tiled=True, blockxsize=512,
        blockysize=512, compress="deflate", SPARSE_OK=True,
    )  # fmt: skip


def complex_band(w: World) -> bytes:
    import numpy as np

    return geotiff(
        w.tmp / "complex.tif", dtype="complex64", data=np.ones((1, 64, 64), np.complex64)
    )


def past_the_pole(w: World) -> bytes:
    import numpy as np
    from rasterio.transform import from_origin

    return geotiff(
        w.tmp / "pole.tif", crs="EPSG:4326", transform=from_origin(5.0, 95.0, 0.1, 0.1),
        data=np.ones((1, 64, 64), np.uint8),
    )  # fmt: skip


def _fixed(path: str) -> Callable[[World], str]:
    return lambda w: path


def deep(n: int) -> Any:
    v: Any = [0]
    for _ in range(n):
        v = [v]
    return v


def _cases() -> list[Case]:
    fields = "/api/v1/fields"
    jobs = "/api/v1/jobs"
    out = [
        # --- numbers ---------------------------------------------------------------------
        Case("job row_spacing NaN", "POST", lambda w: jobs,
             lambda w: job_body(w, row_spacing=NAN), "row_spacing"),
        Case("job sowing_direction NaN", "POST", lambda w: jobs,
             lambda w: job_body(w, sowing_direction_deg=NAN), "sowing_direction_deg"),
        Case("job ab_line NaN", "POST", lambda w: jobs,
             lambda w: job_body(w, sowing_direction_deg=None, ab_line={
                 "lon_a": NAN, "lat_a": LAT0, "lon_b": LON0, "lat_b": LAT0 + DLAT}), "lon_a"),
        Case("job headland inf", "POST", lambda w: jobs,
             lambda w: job_body(w, headland_m=float("inf")), "headland_m"),
        Case("job speed 10**400", "POST", lambda w: jobs,
             lambda w: job_body(w, speed=10**400), "speed"),
        Case("field coordinate 10**400", "POST", lambda w: fields,
             lambda w: field_body(boundary=polygon([[10**400, LAT0], *ring()[1:-1],
                                                    [10**400, LAT0]])), "boundary"),
        Case("field coordinate NaN", "POST", lambda w: fields,
             lambda w: field_body(boundary=polygon([[NAN, LAT0], *ring()[1:-1], [NAN, LAT0]])),
             "boundary"),
        Case("field coordinate a string", "POST", lambda w: fields,
             lambda w: field_body(boundary=polygon([["5", LAT0], *ring()[1:]])), "boundary"),
        Case("field hole NaN", "POST", lambda w: fields,
             lambda w: field_body(holes=[polygon([[NAN, NAN]] * 4)]), "holes"),
        Case("field hole equal to the boundary", "POST", lambda w: fields,
             lambda w: field_body(holes=[polygon()]), "holes"),
        Case("field across the antimeridian", "POST", lambda w: fields,
             lambda w: field_body(boundary=polygon([[179.9995, -17.0], [-179.9995, -17.0],
                                                    [-179.9995, -16.999], [179.9995, -16.999],
                                                    [179.9995, -17.0]])), "antimeridian"),
        Case("field boundary nested too deep", "POST", lambda w: fields,
             lambda w: field_body(boundary={"type": "Polygon",
                                            "coordinates": deep(24)}),
             "boundary"),
        Case("field patch boundary NaN", "PATCH", lambda w: f"{fields}/{w.field_id}",
             lambda w: raw_json({"boundary": polygon([[NAN, LAT0], *ring()[1:-1], [NAN, LAT0]])}),
             "boundary"),
        # --- text ------------------------------------------------------------------------
        Case("field name NUL", "POST", lambda w: fields, lambda w: field_body(name="a\x00b"),
             "name"),
        Case("field name lone surrogate", "POST", lambda w: fields,
             lambda w: field_body(name="a\ud800b"), "name"),
        Case("field geometry property NUL", "POST", lambda w: fields,
             lambda w: field_body(boundary={"type": "Feature", "properties": {"n": "\x00"},
                                            "geometry": polygon()}), "boundary"),
        Case("field patch name NUL", "PATCH", lambda w: f"{fields}/{w.field_id}",
             lambda w: raw_json({"name": "x\x00"}), "name"),
        Case("job name NUL", "POST", lambda w: jobs, lambda w: job_body(w, name="j\x00"), "name"),
        Case("job name lone surrogate", "POST", lambda w: jobs,
             lambda w: job_body(w, name="j\udfff"), "name"),
        Case("job field_id NUL", "POST", lambda w: jobs,
             lambda w: job_body(w, field_id="x\x00"), "field_id"),
        Case("job vehicle_id NUL", "POST", lambda w: jobs,
             lambda w: job_body(w, vehicle_id="v\x00"), "vehicle_id"),
        Case("job rename NUL", "PATCH", lambda w: f"{jobs}/{w.job_id}",
             lambda w: raw_json({"name": "j\x00"}), "name"),
        Case("vehicle name NUL", "POST", lambda w: "/api/v1/vehicles",
             lambda w: raw_json({"id": "v1", "name": "v\x00"}), "name"),
        Case("login username NUL", "POST", lambda w: "/api/v1/auth/token",
             lambda w: {"data": {"username": "a\x00", "password": "x"}}, "username",
             statuses=(401, 422)),
        # --- dates -----------------------------------------------------------------------
        Case("job start_at year 9999 -14:00", "POST", lambda w: jobs,
             lambda w: job_body(w, start_at="9999-12-31T23:59:59-14:00"), "start_at"),
        Case("job start_at year 1900", "POST", lambda w: jobs,
             lambda w: job_body(w, start_at="1900-01-01T00:00:00Z"), "start_at"),
        # --- ids in the path -------------------------------------------------------------
        *(
            Case(f"{m} {p} NUL id", m, _fixed(p), names="path", statuses=(404, 422))
            for m, p in [
                ("GET", f"{fields}/%00"), ("DELETE", f"{fields}/%00"),
                ("GET", f"{fields}/%00/orthophoto"), ("GET", f"{jobs}/%00"),
                ("GET", f"{jobs}/%00/plan"), ("GET", f"{jobs}/%00/photos"),
                ("GET", f"{jobs}/%00/weedmap"), ("DELETE", f"{jobs}/%00"),
                ("GET", "/api/v1/vehicles/%00"), ("GET", "/api/v1/photos/%00"),
            ]
        ),
        Case("GET jobs status NUL", "GET", lambda w: f"{jobs}?status=%00", names="query"),
        # --- files -----------------------------------------------------------------------
        Case("import features 5", "POST", lambda w: f"{fields}/import",
             lambda w: upload("f.geojson", b'{"type": "FeatureCollection", "features": 5}'),
             "file"),
        Case("import geometry NaN", "POST", lambda w: f"{fields}/import",
             lambda w: upload("f.geojson", json.dumps(polygon([[NAN, LAT0], *ring()[1:-1],
                                                              [NAN, LAT0]])).encode()), "file"),
        Case("import taskdata zip bomb", "POST", lambda w: f"{fields}/import",
             lambda w: upload("t.zip", zip_bomb()), "file", statuses=(413,)),
        Case("import name NUL", "POST", lambda w: f"{fields}/import",
             lambda w: upload("f.geojson", json.dumps(polygon()).encode(), name="a\x00"),
             "name"),
        Case("orthophoto 0 bytes", "POST", lambda w: f"{fields}/{w.field_id}/orthophoto",
             lambda w: upload("o.tif", b""), "file"),
        Case("orthophoto complex band", "POST", lambda w: f"{fields}/{w.field_id}/orthophoto",
             lambda w: upload("o.tif", complex_band(w)), "file"),
        Case("orthophoto past the pole", "POST", lambda w: f"{fields}/{w.field_id}/orthophoto",
             lambda w: upload("o.tif", past_the_pole(w)), "file"),
        Case("orthophoto sparse 60000 px square", "POST",
             lambda w: f"{fields}/{w.field_id}/orthophoto",
             lambda w: upload("o.tif", sparse_huge(w)), "file", statuses=(413,)),
        Case("photo 13000 px square", "POST", lambda w: f"{jobs}/{w.job_id}/photos",
             lambda w: upload("p.png", png_header(13000, 13000), sample_id=w.sample_id),
             "file", statuses=(413,)),
        Case("photo sample_id NUL", "POST", lambda w: f"{jobs}/{w.job_id}/photos",
             lambda w: upload("p.png", png_header(10, 10), sample_id="s\x00"), "sample_id"),
        Case("upload chunked over the limit", "POST", lambda w: f"{fields}/import",
             lambda w: {"content": _endless(), "headers": {
                 "Content-Type": "multipart/form-data; boundary=x"}}, "limit",
             statuses=(413,)),
    ]  # fmt: skip
    return out


def _endless(total_mb: int = 64) -> Any:
    """A body of `total_mb` sent in chunks without a Content-Length: the limit must count
    (TestClient reads it whole first: tests/server/api/test_uploads.py streams 2 GB to a real
    server)."""
    block = b"x" * (1024 * 1024)

    def gen() -> Any:
        yield b'--x\r\nContent-Disposition: form-data; name="file"; filename="f"\r\n\r\n'
        for _ in range(total_mb):
            yield block

    return gen()


CASES = _cases()


def make_world(c: TestClient, h: dict[str, str], tmp: Path) -> World:
    r = c.post("/api/v1/fields", json={"name": "f", "boundary": polygon()}, headers=h)
    assert r.status_code == 201, r.text
    field_id = r.json()["id"]
    r = c.post(
        "/api/v1/jobs",
        json={"field_id": field_id, "row_spacing": 0.5, "sowing_direction_deg": 0.0,
              "sampling": {"spacing_m": 10.0, "every_lanes": 4}},
        headers=h,
    )  # fmt: skip
    assert r.status_code == 201, r.text
    job_id = r.json()["id"]
    plan = c.get(f"/api/v1/jobs/{job_id}/plan", headers=h).json()
    sample = next(w["id"] for w in plan["waypoints"] if w["kind"] == "sample")
    return World(field_id, job_id, sample, tmp)


def stored(c: TestClient, h: dict[str, str], w: World) -> Any:
    """What the API shows is stored: fields, jobs, the job's photos, vehicles."""
    return (
        c.get("/api/v1/fields", headers=h).json(),
        [{k: v for k, v in j.items() if k != "updated_at"}
         for j in c.get("/api/v1/jobs", headers=h).json()],
        c.get(f"/api/v1/jobs/{w.job_id}/photos", headers=h).json(),
        c.get("/api/v1/vehicles", headers=h).json(),
    )  # fmt: skip


def request_of(case: Case, w: World, h: dict[str, str]) -> tuple[str, str, dict[str, Any]]:
    """The case's method, path and TestClient arguments (its files made now)."""
    kw = case.kwargs(w)
    kw["headers"] = {**h, **kw.pop("headers", {})}
    return case.method, case.path(w), kw


def send(c: TestClient, case: Case, w: World, h: dict[str, str]) -> Any:
    method, path, kw = request_of(case, w, h)
    return c.request(method, path, **kw)
