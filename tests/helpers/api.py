"""The base station under test: its databases (SQLite and a real PostgreSQL), settings, users,
a field, and a simulated vehicle on its embedded router.

PostgreSQL: `AGBOT_TEST_PG_URL` (default the machine's, trust auth, database `test`); each
test gets a database of its own, dropped after.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from server.core.config import Settings
from vehicle_agent.sim.harness import free_port

PG_URL = os.environ.get("AGBOT_TEST_PG_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test")
ADMIN_TOKEN = "test-admin-token-" + uuid.uuid4().hex


def _pg_admin() -> Any:
    import psycopg

    return psycopg.connect(PG_URL.replace("postgresql+psycopg", "postgresql"), autocommit=True)


@contextmanager
def database_url(kind: str, tmp_path: Path) -> Iterator[str]:
    """A fresh database of `kind` ("sqlite" or "postgresql"), dropped after. Where PostgreSQL
    does not answer the test is skipped, except under CI (`AGBOT_CI=1`): there it fails."""
    if kind == "sqlite":
        yield f"sqlite:///{tmp_path / 'agbot.db'}"
        return
    try:
        admin = _pg_admin()
    except Exception as e:
        if os.environ.get("AGBOT_CI"):
            raise
        pytest.skip(f"no PostgreSQL at {PG_URL}: {e}")
    name = f"agbot_{uuid.uuid4().hex[:12]}"
    admin.execute(f'CREATE DATABASE "{name}"')
    try:
        yield PG_URL.rsplit("/", 1)[0] + f"/{name}"
    finally:
        admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        admin.close()


def base_settings(*, db_url: str | None, tmp_path: Path, **changes: Any) -> Settings:
    """The base station's settings for a test: its data under `tmp_path`, a free Zenoh port,
    the test's admin token; `changes` override any of them."""
    base: dict[str, Any] = {
        "data_dir": tmp_path / "data",
        "db_url": db_url,
        "zenoh_listen": [f"tcp/127.0.0.1:{free_port()}"],
        "admin_token": ADMIN_TOKEN,
        "secret_key": "k" * 48,
    }
    base.update(changes)
    return Settings(**base)


def admin_headers() -> dict[str, str]:
    return {"Authorization": f"Bearer {ADMIN_TOKEN}"}


def login(c: TestClient, username: str, password: str) -> dict[str, str]:
    r = c.post("/api/v1/auth/token", data={"username": username, "password": password})
    assert r.status_code == 200, r.text
    return {"Authorization": f"Bearer {r.json()['access_token']}"}


def farmer(c: TestClient, username: str = "anna") -> dict[str, str]:
    r = c.post(
        "/api/v1/users",
        json={"username": username, "password": "correct horse battery"},
        headers=admin_headers(),
    )
    assert r.status_code == 201, r.text
    return login(c, username, "correct horse battery")


# a 40 x 60 m rectangle near Wageningen, in WGS84
LON0, LAT0 = 5.6650, 51.9850
DLON, DLAT = 40 / (111_320 * 0.6157), 60 / 111_320


def rectangle(w: float = 1.0, h: float = 1.0) -> dict[str, Any]:
    ring = [
        [LON0, LAT0],
        [LON0 + w * DLON, LAT0],
        [LON0 + w * DLON, LAT0 + h * DLAT],
        [LON0, LAT0 + h * DLAT],
        [LON0, LAT0],
    ]
    return {"type": "Polygon", "coordinates": [ring]}


def small_job(field_id: str, vehicle_id: str) -> dict[str, Any]:
    """A job's spec that plans quickly on a small field (`rectangle(0.4, 0.4)`): a few lanes,
    a sample every 6 m on every second one."""
    return {
        "field_id": field_id,
        "row_spacing": 0.5,
        "sowing_direction_deg": 0.0,
        "headland_m": 3.0,
        "sampling": {"spacing_m": 6.0, "every_lanes": 2},
        "vehicle_id": vehicle_id,
    }


@dataclass
class SimVehicle:
    """A simulated vehicle on the app's embedded router, as its registered self."""

    agent: Any
    platform: Any
    link: Any
    session: Any

    def close(self) -> None:
        self.link.close()
        self.session.close()


def vehicle_session(settings: Settings, creds: dict[str, Any]) -> Any:
    """A Zenoh link on the app's router as the vehicle whose credentials `creds` POST
    /vehicles gave."""
    from protocol.transport import ZenohEndpoints
    from transport import ZenohLink

    return ZenohLink(
        ZenohEndpoints(
            mode="client",
            connect=settings.zenoh_listen,
            user=creds["zenoh_user"],
            password=creds["zenoh_password"],
        )
    )


def sim_vehicle(
    settings: Settings, creds: dict[str, Any], mission: Any, state_file: Path
) -> SimVehicle:
    """The stepped simulator (as fast as it computes) driving `mission` for the vehicle whose
    credentials `creds` POST /vehicles gave."""
    from protocol.keys import VehicleKeys
    from protocol.vehicle import VehicleParams
    from vehicle_agent.bootstrap import resume_point
    from vehicle_agent.link.agent_link import AgentLink
    from vehicle_agent.link.mission_client import MissionClient
    from vehicle_agent.platforms.sim import SimPlatform, world_for
    from vehicle_agent.runner import MissionAgent

    session = vehicle_session(settings, creds)
    mc = MissionClient.open(mission.mission_id, state_file)
    nxt, start = resume_point(mission, mc, VehicleParams())
    platform = SimPlatform(
        mission.legs[nxt], start=start, world=world_for(mission.legs, row_spacing=0.5, track=1.0)
    )
    link = AgentLink(
        session, VehicleKeys(settings.farm, creds["zenoh_user"]), clock=lambda: platform.time
    )
    agent = MissionAgent(link, mc, platform, geofence=mission.geofence)
    return SimVehicle(agent, platform, link, session)


def heartbeat(
    settings: Settings,
    creds: dict[str, Any],
    *,
    mode: Any = "idle",
    reasons: tuple[str, ...] = (),
) -> None:
    """One heartbeat from the vehicle whose credentials `creds` POST /vehicles gave, over
    the app's router: the base counts it connected for the next 3 s (a start needs that)."""
    from protocol.keys import VehicleKeys
    from protocol.messages import Heartbeat
    from vehicle_agent.link.agent_link import AgentLink

    session = vehicle_session(settings, creds)
    link = AgentLink(session, VehicleKeys(settings.farm, creds["zenoh_user"]))
    try:
        for _ in range(20):  # the router may take the new credentials a moment later
            hb = Heartbeat(t=0.0, mode=mode, uptime_s=0.0, reasons=list(reasons))
            if link.heartbeat(hb) is not None:
                return
        raise AssertionError("the base did not answer the vehicle's heartbeat")
    finally:
        link.close()
        session.close()


def telemetry(
    settings: Settings,
    creds: dict[str, Any],
    *,
    battery: float,
    at: tuple[float, float] = (2.0, 2.0),
) -> None:
    """The vehicle's telemetry at `at` (its mission's local frame [m]) with its state of
    charge, over the app's router for a second (the router may take its new credentials a
    moment later)."""
    import time

    from protocol.keys import VehicleKeys
    from protocol.messages import Telemetry
    from vehicle_agent.link.agent_link import AgentLink

    session = vehicle_session(settings, creds)
    link = AgentLink(session, VehicleKeys(settings.farm, creds["zenoh_user"]))
    try:
        for k in range(10):
            link.publish(Telemetry(
                t=0.1 * k, mode="running", x=at[0], y=at[1], theta=0.0, speed=0.0,
                beta=(0.0,) * 4, phidot=(0.0,) * 4, torque=(0.0,) * 4, kd=20.0, p_i=0.0,
                gps_ok=True, position_sigma=0.01, battery=battery,
            ))  # fmt: skip
            time.sleep(0.1)
    finally:
        link.close()
        session.close()


def wait_done(c: TestClient, h: dict[str, str], job_id: str, timeout_s: float = 10.0) -> Any:
    """The job once the supervisor has recorded it done (it syncs about every second)."""
    import time

    deadline = time.time() + timeout_s
    got: dict[str, Any] = {}
    while time.time() < deadline:
        got = c.get(f"/api/v1/jobs/{job_id}", headers=h).json()
        if got["status"] == "done":
            break
        time.sleep(0.2)
    assert got["status"] == "done" and got["legs_done"] == got["legs_total"], got
    return got
