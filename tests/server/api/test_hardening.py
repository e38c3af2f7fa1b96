"""Issue 15, part B: the limits behind the bad-input suite, one property each: a photo can be
deleted, times are kept as instants, tokens stay out of URLs, logins are limited per client
and in hashes at once, files are private, secrets long, the bridge keeps vehicles to their
own missions."""

from __future__ import annotations

import argparse
import stat
import uuid
from collections.abc import Callable
from datetime import datetime
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from hypothesis import given
from hypothesis import strategies as st
from pydantic import ValidationError

from server.app import create_app
from server.core.config import Settings
from server.core.security import LoginLimiter
from tests.helpers.api import admin_headers, farmer, rectangle
from tests.helpers.photos import soil_photo

JOB = {"row_spacing": 0.5, "sowing_direction_deg": 0.0,
       "sampling": {"spacing_m": 10.0, "every_lanes": 4}}  # fmt: skip


def _job(c: TestClient, h: dict[str, str], **extra: Any) -> dict[str, Any]:
    name = f"f{uuid.uuid4().hex[:8]}"
    r = c.post("/api/v1/fields", json={"name": name, "boundary": rectangle()}, headers=h)
    assert r.status_code == 201, r.text
    r = c.post("/api/v1/jobs", json={**JOB, "field_id": r.json()["id"], **extra}, headers=h)
    assert r.status_code == 201, r.text
    job: dict[str, Any] = r.json()
    return job


def test_a_deleted_photo_leaves_the_job_its_file_and_its_weed_map(
    client: TestClient, settings_for: Callable[..., Settings]
) -> None:
    h = farmer(client)
    job = _job(client, h)
    plan = client.get(f"/api/v1/jobs/{job['id']}/plan", headers=h).json()
    samples = [w["id"] for w in plan["waypoints"] if w["kind"] == "sample"][:2]
    shas = []
    for i, sample in enumerate(samples):
        r = client.post(
            f"/api/v1/jobs/{job['id']}/photos",
            data={"sample_id": sample},
            files={"file": ("p.jpg", soil_photo(seed=i))},
            headers=h,
        )
        assert r.status_code == 201, r.text
        shas.append(r.json()["sha256"])
    url = f"/api/v1/jobs/{job['id']}/weedmap"
    assert client.get(url, headers=h).json()["properties"]["samples"] == 2
    store = client.app.state.agbot.bridge.photos  # type: ignore[attr-defined]
    assert client.delete(f"/api/v1/jobs/{job['id']}/photos/{shas[0]}", headers=h).status_code == 204
    assert [
        p["sha256"] for p in client.get(f"/api/v1/jobs/{job['id']}/photos", headers=h).json()
    ] == shas[1:]
    assert not store.path(shas[0]).exists() and not store.meta_path(shas[0]).exists()
    assert client.get(url, headers=h).json()["properties"]["samples"] == 1
    assert client.get(f"/api/v1/photos/{shas[0]}", headers=h).status_code == 404
    # again, or another job's id: nothing there
    assert client.delete(f"/api/v1/jobs/{job['id']}/photos/{shas[0]}", headers=h).status_code == 404
    other = _job(client, h)
    r = client.delete(f"/api/v1/jobs/{other['id']}/photos/{shas[1]}", headers=h)
    assert r.status_code == 404 and store.path(shas[1]).exists()


@pytest.mark.parametrize(
    "start_at", ["2027-04-01T06:00:00+02:00", "2027-04-01T06:00:00-14:00", "2099-12-31T23:59:59Z"]
)
def test_start_at_reads_back_as_the_same_instant(client: TestClient, start_at: str) -> None:
    h = admin_headers()
    job = _job(client, h, start_at=start_at)
    got = client.get(f"/api/v1/jobs/{job['id']}", headers=h).json()["start_at"]
    assert datetime.fromisoformat(got) == datetime.fromisoformat(start_at)
    assert datetime.fromisoformat(got).utcoffset() is not None
    assert client.get("/api/v1/jobs", headers=h).status_code == 200


def test_a_token_in_the_query_opens_the_event_stream_only(client: TestClient) -> None:
    token = farmer(client)["Authorization"].split()[1]
    assert client.get(f"/api/v1/fields?access_token={token}").status_code == 401
    assert client.get("/api/v1/fields", headers={"Authorization": f"Bearer {token}"}).is_success


def test_logins_over_the_hash_slots_are_refused_at_once(client: TestClient) -> None:
    farmer(client)
    limiter: LoginLimiter = client.app.state.agbot.limiter  # type: ignore[attr-defined]
    form = {"username": "anna", "password": "correct horse battery"}
    slots = [limiter.hashing() for _ in range(client.app.state.agbot.settings.login_hashes_max)]  # type: ignore[attr-defined]
    for slot in slots:  # every slot taken, as by that many logins hashing
        slot.__enter__()
    r = client.post("/api/v1/auth/token", data=form)
    assert r.status_code == 503 and r.headers["Retry-After"] == "1"
    for slot in slots:
        slot.__exit__(None, None, None)
    assert client.post("/api/v1/auth/token", data=form).status_code == 200
    m = client.get("/api/v1/metrics", headers=admin_headers()).json()
    assert m["login_refused_busy"] == 1
    assert client.get("/api/v1/metrics", headers=farmer(client, "bert")).status_code == 403


@given(st.lists(st.text(min_size=1, max_size=3), max_size=200), st.integers(1, 20))
def test_the_login_limiter_forgets_the_oldest_clients_beyond_its_size(
    clients: list[str], size: int
) -> None:
    limiter = LoginLimiter(2, 60.0, max_clients=size)
    for c in clients:
        limiter.failed(c)
        assert len(limiter) <= size
    if clients:  # the latest is remembered
        limiter.failed(clients[-1])
        assert limiter.retry_after(clients[-1]) is not None


def test_the_data_is_private_from_the_start(settings_for: Callable[..., Settings]) -> None:
    s = settings_for(db_url=None, secret_key=None)
    with TestClient(create_app(s)) as c:
        h = admin_headers()
        job = _job(c, h)
        plan = c.get(f"/api/v1/jobs/{job['id']}/plan", headers=h).json()
        sample = next(w["id"] for w in plan["waypoints"] if w["kind"] == "sample")
        r = c.post(f"/api/v1/jobs/{job['id']}/photos", data={"sample_id": sample},
                   files={"file": ("p.png", soil_photo("PNG"))}, headers=h)  # fmt: skip
        assert r.status_code == 201, r.text

    def mode(p: Path) -> int:
        return stat.S_IMODE(p.stat().st_mode)

    files = [p for p in s.data_dir.rglob("*") if p.is_file()]
    dirs = [s.data_dir, *(p for p in s.data_dir.rglob("*") if p.is_dir())]
    assert {"agbot.db", "secret_key"} <= {p.name for p in files}
    assert any(p.suffix == ".bin" for p in files)  # the photo
    assert {str(p): oct(mode(p)) for p in files if mode(p) & 0o077} == {}
    assert {str(p): oct(mode(p)) for p in dirs if mode(p) != 0o700} == {}


@pytest.mark.parametrize("field", ["admin_token", "secret_key"])
def test_short_secrets_are_refused_with_a_message(
    field: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    from agbot.cli._common import CliError
    from agbot.cli.server import server_settings

    with pytest.raises(ValidationError, match="at least 32 characters"):
        Settings.model_validate({field: "x" * 31})
    Settings.model_validate({field: "x" * 32})
    monkeypatch.setenv(f"AGBOT_{field.upper()}", "change-me")
    args = argparse.Namespace(**dict.fromkeys(
        ["data_dir", "host", "port", "db", "farm", "zenoh_listen", "zenoh_connect",
         "viser_port", "tiles", "tile_url", "tile_attribution"]))  # fmt: skip
    with pytest.raises(CliError, match=f"AGBOT_{field.upper()}: .*at least 32 characters"):
        server_settings(args)
