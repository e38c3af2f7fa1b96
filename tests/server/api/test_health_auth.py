"""Health, login (argon2, JWT with an algorithm allow-list, rate limit), users."""

from __future__ import annotations

import base64
import json
import time
from collections.abc import Callable
from datetime import UTC, datetime, timedelta

import jwt
from fastapi.testclient import TestClient

from server.app import create_app
from server.core.config import Settings
from tests.helpers.api import admin_headers, farmer, login


def test_health_names_the_database(client: TestClient, db_url: str) -> None:
    r = client.get("/api/v1/health")
    assert r.status_code == 200
    body = r.json()
    assert body["status"] == "ok" and body["zenoh"] == "router"  # embedded by default
    assert body["database"] == ("sqlite" if db_url.startswith("sqlite") else "postgresql")
    assert body["rehearser"] is False  # create_app without one: the UI asks it nothing


def test_login_gives_a_token_that_opens_the_api(client: TestClient) -> None:
    h = farmer(client)
    me = client.get("/api/v1/users/me", headers=h)
    assert me.status_code == 200 and me.json()["username"] == "anna"
    assert me.json()["role"] == "farmer"
    assert client.get("/api/v1/fields", headers=h).status_code == 200
    assert client.get("/api/v1/fields").status_code == 401


def test_wrong_passwords_are_refused_and_then_rate_limited(client: TestClient) -> None:
    farmer(client)
    for _ in range(5):
        r = client.post("/api/v1/auth/token", data={"username": "anna", "password": "nope-nope"})
        assert r.status_code == 401
    r = client.post("/api/v1/auth/token", data={"username": "anna", "password": "nope-nope"})
    assert r.status_code == 429 and "Retry-After" in r.headers
    # even the right password waits out the window
    r = client.post(
        "/api/v1/auth/token", data={"username": "anna", "password": "correct horse battery"}
    )
    assert r.status_code == 429
    # the limit is the client's: trying other user names from it waits too
    r = client.post("/api/v1/auth/token", data={"username": "nobody", "password": "whatever1"})
    assert r.status_code == 429


def _b64(obj: object) -> str:
    return base64.urlsafe_b64encode(json.dumps(obj).encode()).rstrip(b"=").decode()


def test_forged_expired_and_unsigned_tokens_are_refused(client: TestClient) -> None:
    h = farmer(client)
    token = h["Authorization"].split()[1]
    sub = jwt.decode(token, options={"verify_signature": False})["sub"]
    exp = int((datetime.now(UTC) + timedelta(hours=1)).timestamp())
    unsigned = f"{_b64({'alg': 'none', 'typ': 'JWT'})}.{_b64({'sub': sub, 'exp': exp})}."
    forged = jwt.encode({"sub": sub, "exp": exp}, "not-the-key" * 4, algorithm="HS256")
    expired = jwt.encode(
        {"sub": sub, "exp": int(datetime.now(UTC).timestamp()) - 10}, "k" * 48, algorithm="HS256"
    )
    for bad in (unsigned, forged, expired, "garbage"):
        r = client.get("/api/v1/users/me", headers={"Authorization": f"Bearer {bad}"})
        assert r.status_code == 401, bad


def test_only_admins_create_users_and_names_are_unique(client: TestClient) -> None:
    h = farmer(client)
    body = {"username": "bert", "password": "another long one"}
    assert client.post("/api/v1/users", json=body, headers=h).status_code == 403
    assert client.post("/api/v1/users", json=body, headers=admin_headers()).status_code == 201
    assert client.post("/api/v1/users", json=body, headers=admin_headers()).status_code == 409
    short = {"username": "cato", "password": "short"}
    r = client.post("/api/v1/users", json=short, headers=admin_headers())
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "password"]
    login(client, "bert", "another long one")


def test_users_and_the_signing_key_survive_a_restart(
    settings_for: Callable[..., Settings],
) -> None:
    s = settings_for(secret_key=None)  # the key is made once and kept in the data dir
    with TestClient(create_app(s)) as c:
        h = farmer(c)
    with TestClient(create_app(s)) as c:
        assert c.get("/api/v1/users/me", headers=h).status_code == 200


def test_cors_answers_only_the_allowed_origins(settings_for: Callable[..., Settings]) -> None:
    import pytest

    mp = pytest.MonkeyPatch()
    mp.setenv("AGBOT_CORS_ORIGINS", "https://farm.example, http://tablet.local:8000")
    try:
        origins = Settings().cors_origins  # the environment's comma-separated list
    finally:
        mp.undo()
    assert origins == ["https://farm.example", "http://tablet.local:8000"]
    with TestClient(create_app(settings_for(cors_origins=origins))) as c:
        pre = {"Access-Control-Request-Method": "POST",
               "Access-Control-Request-Headers": "authorization"}  # fmt: skip
        ok = c.options("/api/v1/jobs", headers={"Origin": "https://farm.example", **pre})
        assert ok.status_code == 200
        assert ok.headers["access-control-allow-origin"] == "https://farm.example"
        bad = c.options("/api/v1/jobs", headers={"Origin": "https://evil.example", **pre})
        assert bad.status_code == 400 and "access-control-allow-origin" not in bad.headers
        r = c.get("/api/v1/health", headers={"Origin": "https://evil.example"})
        assert r.status_code == 200 and "access-control-allow-origin" not in r.headers
    # no list: no CORS headers at all (the UI is served from the same origin)
    with TestClient(create_app(settings_for())) as c:
        r = c.get("/api/v1/health", headers={"Origin": "https://farm.example"})
        assert "access-control-allow-origin" not in r.headers


def test_a_deleted_users_token_is_refused_within_a_second(client: TestClient) -> None:
    """Users are looked up once a second at most (server.api.deps.UserCache): a burst with
    one token costs one query, and a user deleted is refused soon after."""
    import sqlalchemy as sa

    from server.core.db import transaction
    from server.models import User

    h = farmer(client)
    assert client.get("/api/v1/users/me", headers=h).status_code == 200
    with transaction(client.app.state.agbot.sessions) as s:  # type: ignore[attr-defined]
        s.execute(sa.delete(User).where(User.username == "anna"))
    time.sleep(1.1)
    r = client.get("/api/v1/users/me", headers=h)
    assert r.status_code == 401 and "no longer exists" in r.json()["detail"]
