"""The embedded router asks for credentials and keeps each vehicle to its own keys; a vehicle
registered while a job runs gets in once none runs, and nobody is cut off meanwhile."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from protocol.keys import VehicleKeys
from protocol.messages import Event, Heartbeat
from protocol.transport import ZenohEndpoints
from server.app import create_app
from server.core.config import Settings
from server.zenoh_access import Credentials, access_control, loopback
from tests.helpers.api import ADMIN_TOKEN, farmer, rectangle
from transport import LinkError, ZenohLink
from vehicle_agent.link.agent_link import AgentLink
from vehicle_agent.sim.harness import free_port

from ..viz.test_viz import _tel

ADMIN = {"Authorization": f"Bearer {ADMIN_TOKEN}"}


@pytest.fixture
def app(tmp_path: Path) -> Iterator[tuple[TestClient, str]]:
    ep = f"tcp/127.0.0.1:{free_port()}"
    st = Settings(
        data_dir=tmp_path, zenoh_listen=[ep], admin_token=ADMIN_TOKEN, secret_key="k" * 48
    )
    with TestClient(create_app(st)) as c:
        yield c, ep


def _vehicle(c: TestClient, vid: str) -> dict[str, Any]:
    r = c.post("/api/v1/vehicles", json={"id": vid}, headers=ADMIN)
    assert r.status_code == 201, r.text
    return dict(r.json())


def _as(ep: str, user: str | None, password: str | None) -> ZenohLink:
    return ZenohLink(ZenohEndpoints(mode="client", connect=[ep], user=user, password=password))


def _wait(cond: Any, timeout: float = 5.0) -> bool:
    deadline = time.time() + timeout
    while time.time() < deadline:
        if cond():
            return True
        time.sleep(0.05)
    return False


def test_only_known_credentials_get_in_and_each_vehicle_keeps_to_its_keys(
    app: tuple[TestClient, str],
) -> None:
    c, ep = app
    bridge = c.app.state.agbot.bridge  # type: ignore[attr-defined]
    a, b = _vehicle(c, "av01"), _vehicle(c, "av02")
    assert a["zenoh_active"] and b["zenoh_active"]
    for user, password in ((None, None), ("av01", "wrong"), ("nobody", a["zenoh_password"])):
        with pytest.raises(LinkError):
            _as(ep, user, password)
    s = _as(ep, "av01", a["zenoh_password"])
    try:
        own = AgentLink(s, VehicleKeys("farm", "av01"))
        spoof = AgentLink(s, VehicleKeys("farm", "av02"), timeout_s=0.5)
        assert own.heartbeat(Heartbeat(t=0.0, mode="idle", uptime_s=1.0)) is not None
        own.publish_event(Event(t=1.0, kind="mode", detail="idle -> running"))
        own.publish(_tel(1.0, 1.0, 2.0, seq=0))
        # as av02: its heartbeat is not answered, its events and telemetry do not arrive
        assert spoof.heartbeat(Heartbeat(t=0.0, mode="idle", uptime_s=1.0)) is None
        spoof.publish_event(Event(t=1.0, kind="mode", detail="idle -> running"))
        spoof.publish(_tel(1.0, 9.0, 9.0, seq=0))
        assert _wait(lambda: "av01" in bridge.telemetry and len(bridge.events["av01"]) == 1)
        time.sleep(0.5)
        assert "av02" not in bridge.telemetry and not bridge.events.get("av02")
        assert "av02" not in bridge.heartbeats
        # nor does av01 hear what the base tells av02
        heard: list[Any] = []
        sub = s.declare_subscriber("agbot/farm/av02/command", heard.append)
        bridge.command("av02", "pause")
        time.sleep(0.5)
        assert heard == []
        sub.remove()
    finally:
        s.close()


def test_a_vehicle_added_while_a_job_runs_gets_in_when_it_ends(
    app: tuple[TestClient, str],
) -> None:
    c, ep = app
    host = c.app.state.agbot.router  # type: ignore[attr-defined]
    h = farmer(c)
    a = _vehicle(c, "av01")
    fid = c.post("/api/v1/fields", json={"name": "f", "boundary": rectangle()}, headers=h).json()
    job = c.post(
        "/api/v1/jobs",
        json={"field_id": fid["id"], "row_spacing": 0.5, "sowing_direction_deg": 0.0,
              "vehicle_id": "av01"},
        headers=h,
    ).json()  # fmt: skip
    s = _as(ep, "av01", a["zenoh_password"])
    try:
        link = AgentLink(s, VehicleKeys("farm", "av01"))
        # connected: a start needs that
        assert link.heartbeat(Heartbeat(t=0.0, mode="idle", uptime_s=0.0)) is not None
        assert c.post(f"/api/v1/jobs/{job['id']}/commands", json={"command": "start"},
                      headers=h).status_code == 200  # fmt: skip
        opened = host.opened
        b = _vehicle(c, "av02")
        assert not b["zenoh_active"] and host.pending and host.opened == opened
        with pytest.raises(LinkError):
            _as(ep, "av02", b["zenoh_password"])
        # the running vehicle was not cut off
        assert link.heartbeat(Heartbeat(t=0.0, mode="running", uptime_s=1.0)) is not None
        c.post(f"/api/v1/jobs/{job['id']}/commands", json={"command": "abort"}, headers=h)
        assert _wait(lambda: not host.pending, timeout=15.0)
        _as(ep, "av02", b["zenoh_password"]).close()
    finally:
        s.close()


def test_the_credentials_file_is_private_and_the_acl_names_each_vehicle(tmp_path: Path) -> None:
    creds = Credentials(tmp_path / "zenoh" / "credentials.txt")
    creds.set("av01", "p1")
    creds.set("av01", "p2")  # a new password replaces the old
    assert creds.users()["av01"] == "p2" and "base" in creds.users()
    assert (creds.path.stat().st_mode & 0o777) == 0o600
    for bad in ("base", "Bad/User"):
        with pytest.raises(ValueError):
            creds.set(bad, "p")
    with pytest.raises(ValueError):
        creds.set("av02", "a:b")
    acl = access_control("farm", ["av01"])
    assert acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    assert rules["keys-av01"]["key_exprs"] == ["agbot/farm/av01/**"]
    assert loopback("tcp/0.0.0.0:7447") == "tcp/127.0.0.1:7447"
    assert loopback("tcp/[::]:7447") == "tcp/[::1]:7447"


def test_an_agent_with_a_wrong_password_is_told_so(app: tuple[TestClient, str]) -> None:
    import os
    import subprocess
    import sys

    c, ep = app
    _vehicle(c, "av01")
    agbot = str(Path(sys.executable).with_name("agbot"))
    r = subprocess.run(
        [agbot, "agent", "--connect", ep, "--farm", "farm", "--vehicle", "av01",
         "--data-dir", str(Path(c.app.state.agbot.settings.data_dir) / "v"),  # type: ignore[attr-defined]
         "--zenoh-user", "av01"],
        env={**os.environ, "AGBOT_ZENOH_PASSWORD": "not-the-password"},
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    assert "cannot join the Zenoh router" in r.stderr and "as 'av01'" in r.stderr
