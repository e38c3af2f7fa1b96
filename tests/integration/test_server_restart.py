"""`agbot server` killed with SIGKILL while a job runs, and started again: the job, its
progress and its photos are intact, the vehicle (`agbot agent`, its own process) carries on
where it was, and the job completes with every leg served once."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import pytest

from tests.helpers.api import rectangle
from vehicle_agent.sim.harness import free_port

AGBOT = str(Path(sys.executable).with_name("agbot"))
TOKEN = "restart-test-token-0123456789abcdef"


class Api:
    def __init__(self, port: int) -> None:
        self.base = f"http://127.0.0.1:{port}/api/v1"

    def call(self, method: str, path: str, body: Any = None) -> Any:
        req = urllib.request.Request(
            self.base + path,
            method=method,
            data=json.dumps(body).encode() if body is not None else None,
            headers={"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"},
        )
        with urllib.request.urlopen(req, timeout=10) as r:
            data = r.read()
        return json.loads(data) if data[:1] in (b"{", b"[") else data

    def up(self, timeout: float = 30.0) -> bool:
        deadline = time.time() + timeout
        while time.time() < deadline:
            try:
                return bool(self.call("GET", "/health")["status"] == "ok")
            except (urllib.error.URLError, ConnectionError, OSError):
                time.sleep(0.2)
        return False


def _server(data: Path, port: int, zport: int) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [AGBOT, "server", "--data-dir", str(data), "--port", str(port),
         "--zenoh-listen", f"tcp/127.0.0.1:{zport}"],
        env={**os.environ, "AGBOT_ADMIN_TOKEN": TOKEN},
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


@pytest.mark.slow
def test_a_server_killed_mid_job_comes_back_with_everything(tmp_path: Path) -> None:
    port, zport = free_port(), free_port()
    data = tmp_path / "server"
    server = _server(data, port, zport)
    api = Api(port)
    agent = None
    try:
        assert api.up(), server.stderr.read() if server.stderr else ""
        fid = api.call("POST", "/fields", {"name": "f", "boundary": rectangle(0.4, 0.4)})["id"]
        creds = api.call("POST", "/vehicles", {"id": "av01"})
        job = api.call("POST", "/jobs", {
            "field_id": fid, "row_spacing": 0.5, "sowing_direction_deg": 0.0, "headland_m": 3.0,
            "sampling": {"spacing_m": 6.0, "every_lanes": 2}, "vehicle_id": "av01"})  # fmt: skip
        mission = api.call("GET", f"/jobs/{job['id']}/plan")
        (tmp_path / "mission.json").write_text(json.dumps(mission))
        agent = subprocess.Popen(
            [AGBOT, "agent", "--connect", f"tcp/127.0.0.1:{zport}", "--farm", "farm",
             "--vehicle", "av01", "--data-dir", str(tmp_path / "agent"),
             "--zenoh-user", creds["zenoh_user"],
             "--mission", str(tmp_path / "mission.json"), "--speed", "10", "--auto-resume"],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env={**os.environ, "AGBOT_ZENOH_PASSWORD": creds["zenoh_password"]},
        )  # fmt: skip
        # started once the agent is connected (it heartbeats while it waits for a mission)
        deadline = time.time() + 60
        while time.time() < deadline and not api.call("GET", "/vehicles")[0]["connected"]:
            time.sleep(0.2)
        assert api.call("POST", f"/jobs/{job['id']}/commands", {"command": "start"})["status"] == (
            "running"
        )
        deadline = time.time() + 120
        before: dict[str, Any] = {}
        while time.time() < deadline and agent.poll() is None:
            before = api.call("GET", f"/jobs/{job['id']}")
            if before["legs_done"] >= before["legs_total"] // 3:
                break
            time.sleep(0.2)
        assert agent.poll() is None and 0 < before["legs_done"] < before["legs_total"]
        photos_before = api.call("GET", f"/jobs/{job['id']}/photos")
        os.kill(server.pid, signal.SIGKILL)
        server.wait(10)
        time.sleep(3.0)  # the vehicle notices the lost link and holds
        server = _server(data, port, zport)
        assert api.up()
        again = api.call("GET", f"/jobs/{job['id']}")
        assert again["status"] == "running" and again["legs_done"] >= before["legs_done"]
        assert {p["sha256"] for p in photos_before} <= {
            p["sha256"] for p in api.call("GET", f"/jobs/{job['id']}/photos")
        }
        out, _ = agent.communicate(timeout=240)
        assert agent.returncode == 0, out
        deadline = time.time() + 10
        while time.time() < deadline:
            done = api.call("GET", f"/jobs/{job['id']}")
            if done["status"] == "done":
                break
            time.sleep(0.2)
        assert done["status"] == "done" and done["legs_done"] == done["legs_total"]
        photos = api.call("GET", f"/jobs/{job['id']}/photos")
        assert len(photos) == mission["stats"]["samples"]
        progress = json.loads((data / "bridge" / "av01" / "progress.json").read_text())
        served = [r["served"] for r in progress["records"]]
        assert len(served) == done["legs_total"]
        assert sum(s > 1 for s in served) <= 1  # at most the leg in flight was served again
    finally:
        if agent is not None and agent.poll() is None:
            agent.kill()
        server.kill()
        server.wait(10)
