"""Photos uploaded by hand for a sample point: checked (415, 413, 422 naming sample_id, 409 for
a sample that has one), recorded in the database with their analysis, and a photo whose
sidecar reached the disk but not the database recorded when the server starts again."""

from __future__ import annotations

import hashlib
import io
from collections.abc import Callable
from typing import Any

import numpy as np
from fastapi.testclient import TestClient

from server.app import create_app
from server.core.config import Settings
from server.photos import PhotoStore
from server.weedmap import GEOJSON_BLOCK
from server.weeds import job_weed_map
from tests.helpers.api import farmer, rectangle
from tests.helpers.photos import soil_photo
from tests.helpers.weedmap import reference_collection

JOB = {"row_spacing": 0.5, "sowing_direction_deg": 0.0, "headland_m": 4.0,
       "sampling": {"spacing_m": 10.0, "every_lanes": 4}}  # fmt: skip


def _job(
    c: TestClient, h: dict[str, str], boundary: dict[str, Any] | None = None, **spec: Any
) -> tuple[str, list[str]]:
    """A job planned on a field of `boundary` (40 x 60 m by default), its sample points."""
    field = {"name": "f", "boundary": boundary or rectangle()}
    r = c.post("/api/v1/fields", json=field, headers=h)
    assert r.status_code == 201, r.text
    r = c.post("/api/v1/jobs", json={**JOB, "field_id": r.json()["id"], **spec}, headers=h)
    assert r.status_code == 201, r.text
    job_id = r.json()["id"]
    plan = c.get(f"/api/v1/jobs/{job_id}/plan", headers=h).json()
    samples = [w["id"] for w in plan["waypoints"] if w["kind"] == "sample"]
    assert len(samples) >= (1 if spec else 4)
    return job_id, samples


def _upload(
    c: TestClient, h: dict[str, str], job_id: str, sample: str, data: bytes, name: str = "p.jpg"
) -> Any:
    return c.post(
        f"/api/v1/jobs/{job_id}/photos",
        data={"sample_id": sample},
        files={"file": (name, data, "application/octet-stream")},
        headers=h,
    )


def test_an_uploaded_photo_is_placed_at_its_sample_and_analysed(client: TestClient) -> None:
    h = farmer(client)
    job_id, samples = _job(client, h)
    jpeg = soil_photo("JPEG", green=0.3)
    r = _upload(client, h, job_id, samples[0], jpeg)
    assert r.status_code == 201, r.text
    up = r.json()
    assert up["sha256"] == hashlib.sha256(jpeg).hexdigest()
    assert up["source"] == "upload" and up["content_type"] == "image/jpeg"
    plan = client.get(f"/api/v1/jobs/{job_id}/plan", headers=h).json()
    point = next(w for w in plan["waypoints"] if w["id"] == samples[0])
    assert (up["x"], up["y"]) == (point["x"], point["y"])
    r = _upload(client, h, job_id, samples[1], soil_photo("PNG", green=0.05), "p.png")
    assert r.status_code == 201, r.text
    photos = client.get(f"/api/v1/jobs/{job_id}/photos", headers=h).json()
    by = {p["sample_id"]: p for p in photos}
    assert set(by) == {samples[0], samples[1]}
    # more green in the first: the analysis sees it (its cover, whether crop or weed)
    veg = {k: p["analysis"]["vegetation_pct"] for k, p in by.items()}
    assert veg[samples[0]] > veg[samples[1]] + 10
    assert client.get(up["url"], headers=h).content == jpeg
    assert client.get(up["thumbnail_url"], headers=h).headers["content-type"] == "image/png"


def test_bad_uploads_are_refused_and_nothing_is_stored(
    settings_for: Callable[..., Settings],
) -> None:
    with TestClient(create_app(settings_for(max_upload_mb=0.05))) as c:
        h = farmer(c)
        job_id, samples = _job(c, h)
        jpeg = soil_photo()
        assert _upload(c, h, "nope", samples[0], jpeg).status_code == 404
        r = _upload(c, h, job_id, "no-such-sample", jpeg)
        assert r.status_code == 422
        assert r.json()["detail"][0]["loc"] == ["body", "sample_id"]
        r = c.post(
            f"/api/v1/jobs/{job_id}/photos", files={"file": ("p.jpg", jpeg)}, headers=h
        )  # no sample_id at all
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "sample_id"]
        assert _upload(c, h, job_id, samples[0], b"GIF89a" + b"\0" * 100).status_code == 415
        # a JPEG's signature on bytes that do not decode
        assert _upload(c, h, job_id, samples[0], jpeg[:40]).status_code == 415
        noise = np.random.default_rng(1).integers(0, 255, (400, 400, 3), dtype=np.uint8)
        from PIL import Image

        buf = io.BytesIO()
        Image.fromarray(noise).save(buf, format="PNG")
        assert len(buf.getvalue()) > 0.05 * 1024 * 1024
        assert _upload(c, h, job_id, samples[0], buf.getvalue()).status_code == 413
        assert c.get(f"/api/v1/jobs/{job_id}/photos", headers=h).json() == []
        assert _upload(c, h, job_id, samples[0], jpeg).status_code == 201
        r = _upload(c, h, job_id, samples[0], soil_photo(seed=2))
        assert r.status_code == 409 and "has a photo already" in r.json()["detail"]["msg"]
        photos = c.get(f"/api/v1/jobs/{job_id}/photos", headers=h).json()
        assert [p["sha256"] for p in photos] == [hashlib.sha256(jpeg).hexdigest()]
        # without a token: 401
        assert _upload(c, {}, job_id, samples[1], jpeg).status_code == 401


def test_a_photo_on_disk_but_not_in_the_database_is_recorded_at_the_next_start(
    settings_for: Callable[..., Settings],
) -> None:
    settings = settings_for()
    with TestClient(create_app(settings)) as c:
        h = farmer(c)
        job_id, samples = _job(c, h)
        plan = c.get(f"/api/v1/jobs/{job_id}/plan", headers=h).json()
        photos_root = c.app.state.agbot.bridge.photos.root  # type: ignore[attr-defined]
    point = next(w for w in plan["waypoints"] if w["id"] == samples[2])
    # as if the server died between writing the photo and recording it
    png = soil_photo("PNG", seed=3)
    sha = PhotoStore(photos_root).store(
        png,
        {
            "mission_id": plan["mission_id"], "sample_id": samples[2], "seq": point["seq"],
            "x": point["x"], "y": point["y"], "theta": 0.0, "t": 12.5, "bytes": len(png),
            "content_type": "image/png", "vehicle": "av01",
        },
    )  # fmt: skip
    with TestClient(create_app(settings)) as c:
        h = {"Authorization": c.post(
            "/api/v1/auth/token",
            data={"username": "anna", "password": "correct horse battery"},
        ).json()["access_token"]}  # fmt: skip
        h = {"Authorization": f"Bearer {h['Authorization']}"}
        photos = c.get(f"/api/v1/jobs/{job_id}/photos", headers=h).json()
        assert [(p["sha256"], p["sample_id"], p["source"], p["vehicle"]) for p in photos] == [
            (sha, samples[2], "vehicle", "av01")
        ]
        assert c.get(f"/api/v1/photos/{sha}", headers=h).content == png


def test_an_earlier_jobs_weed_map_places_the_samples_of_a_later_one(client: TestClient) -> None:
    """Adaptive sampling from a prior: the first job's photos (weedy in the field's north,
    clean in its south) make its weed map; the second job's budget of samples goes where that
    map's density or uncertainty is highest."""
    h = farmer(client)
    job_id, samples = _job(client, h)
    plan = client.get(f"/api/v1/jobs/{job_id}/plan", headers=h).json()
    points = {w["id"]: w for w in plan["waypoints"] if w["kind"] == "sample"}
    ys = sorted(p["y"] for p in points.values())
    mid = ys[len(ys) // 2]
    for k, sid in enumerate(samples):
        weedy = points[sid]["y"] > mid
        r = _upload(client, h, job_id, sid, soil_photo(green=0.35 if weedy else 0.0, seed=k))
        assert r.status_code == 201, r.text
    covers = {p["sample_id"]: p["analysis"]["weed_cover_pct"]
              for p in client.get(f"/api/v1/jobs/{job_id}/photos", headers=h).json()}  # fmt: skip
    assert min(c for s, c in covers.items() if points[s]["y"] > mid) > 5.0
    field_id = client.get(f"/api/v1/jobs/{job_id}", headers=h).json()["field_id"]
    body = {
        **JOB,
        "field_id": field_id,
        "sampling": {"spacing_m": 10.0, "adaptive": {"prior_job_id": job_id, "budget": 4}},
    }
    r = client.post("/api/v1/jobs", json=body, headers=h)  # fmt: skip
    assert r.status_code == 201, r.text
    assert r.json()["stats"]["samples"] == 4
    later = client.get(f"/api/v1/jobs/{r.json()['id']}/plan", headers=h).json()
    # where the prior (density plus uncertainty) is high: higher than where the first job's
    # regular grid sampled, and towards the weedy north more than that grid
    from server.weeds import prior_of_job

    st = client.app.state.agbot  # type: ignore[attr-defined]
    with st.sessions() as db:
        prior = prior_of_job(db, st.bridge.photos, prior_job_id=job_id, field_id=field_id)
    chosen = np.array([[w["x"], w["y"]] for w in later["waypoints"] if w["kind"] == "sample"])
    grid = np.array([[p["x"], p["y"]] for p in points.values()])
    assert prior.score(chosen, 10.0).mean() > prior.score(grid, 10.0).mean()
    assert prior.score(chosen, 10.0).min() >= np.quantile(prior.score(grid, 10.0), 0.75)
    # the prior must exist, map this field and have photos
    other = client.post("/api/v1/fields", json={"name": "g", "boundary": rectangle(0.5, 0.5)},
                        headers=h).json()["id"]  # fmt: skip
    bare = client.post("/api/v1/jobs", json={**JOB, "field_id": field_id}, headers=h).json()["id"]
    for prior_id, fid, msg in (
        ("nope", field_id, "no job nope"),
        (job_id, other, "mapped another field"),
        (bare, field_id, "has no weed map yet"),
    ):
        b = {**body, "field_id": fid,
             "sampling": {"adaptive": {"prior_job_id": prior_id, "budget": 4}}}  # fmt: skip
        r = client.post("/api/v1/jobs", json=b, headers=h)
        assert r.status_code == 422, r.text
        d = r.json()["detail"][0]
        assert d["loc"] == ["body", "sampling", "adaptive", "prior_job_id"] and msg in d["msg"]


def test_the_weed_map_is_streamed_as_geojson_of_every_cell(client: TestClient) -> None:
    """9,600 cells of 0.5 m (three chunks of text): GeoJSON by its media type, the cells the
    map made from the photos has, in its order, projected and rounded as one by one; the
    collection's properties count the photos and average their cover."""
    h = farmer(client)
    job_id, samples = _job(client, h)
    for k, sid in enumerate(samples[:3]):
        r = _upload(client, h, job_id, sid, soil_photo(green=0.1 * k, seed=k))
        assert r.status_code == 201, r.text
    r = client.get(f"/api/v1/jobs/{job_id}/weedmap?cell_m=0.5", headers=h)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/geo+json"
    covers = [p["analysis"]["weed_cover_pct"]
              for p in client.get(f"/api/v1/jobs/{job_id}/photos", headers=h).json()]  # fmt: skip
    st = client.app.state.agbot  # type: ignore[attr-defined]
    with st.sessions() as db:
        got = job_weed_map(db, st.bridge.photos, job_id=job_id, cell_m=0.5)
    assert len(got.map.cells) > 2 * GEOJSON_BLOCK
    want = reference_collection(
        got.map, got.field.projector, samples=3, mean_cover_pct=round(float(np.mean(covers)), 3)
    )
    assert r.json() == want


def test_a_weed_map_of_too_many_cells_is_refused_naming_cell_m(client: TestClient) -> None:
    """29 ha in cells of 0.25 m is 4.6 million of them, over the map's limit: a 422 on
    `cell_m` before any is made (it was a 500), for the exports too."""
    h = farmer(client)
    sparse = {"sampling": {"spacing_m": 200.0, "every_lanes": 400}}
    job_id, samples = _job(client, h, rectangle(15.0, 8.0), **sparse)
    assert _upload(client, h, job_id, samples[0], soil_photo()).status_code == 201
    url = f"/api/v1/jobs/{job_id}/weedmap"
    r = client.get(f"{url}?cell_m=0.25", headers=h)
    assert r.status_code == 422, r.text
    (err,) = r.json()["detail"]
    assert err["loc"] == ["query", "cell_m"] and "over the limit" in err["msg"]
    for export in ("weedmap.tif", "weedmap.isoxml.zip"):
        r = client.get(f"/api/v1/jobs/{job_id}/{export}?cell_m=0.25", headers=h)
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "cell_m"]
