"""The base station's figures (issue 5), on loopback, the server as its own process
(`agbot server`, uvicorn), SQLite and PostgreSQL side by side in one run:

- `GET /jobs/{id}`: p50/p99 over 500 requests on one keep-alive connection (after 50 warm-up).
- Telemetry fan-out over SSE: 20 clients stream `GET /jobs/{id}/events` while a vehicle's link
  publishes telemetry at 10 Hz over Zenoh for 15 s; latency from the publisher's clock
  (`Telemetry.t`, wall time) to each client's parse; p50/p99 and the share delivered.
- A 2 ha job end to end (SQLite): `agbot demo` on a 100 x 200 m field, the vehicle at
  `--speed` times real time; the wall time, and the simulated time it covered.

`python -m bench.base_station [--skip-job]`.
"""

from __future__ import annotations

import json
import math
import os
import secrets
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx2

from agbot.live_demo import DemoOptions, run_demo
from protocol.keys import VehicleKeys
from protocol.messages import Heartbeat, Telemetry
from protocol.transport import ZenohEndpoints
from transport import ZenohLink
from vehicle_agent.link.agent_link import AgentLink
from vehicle_agent.sim.harness import free_port

AGBOT = str(Path(sys.executable).with_name("agbot"))
PG = "postgresql+psycopg://postgres@127.0.0.1:5432"
CLIENTS, RATE_HZ, STREAM_S = 20, 10.0, 15.0
LON0, LAT0 = 5.6650, 51.9850


def _rectangle(w_m: float, h_m: float) -> dict[str, Any]:
    dlon, dlat = 1 / (111_320 * math.cos(math.radians(LAT0))), 1 / 111_320
    x1, y1 = LON0 + w_m * dlon, LAT0 + h_m * dlat
    ring = [[LON0, LAT0], [x1, LAT0], [x1, y1], [LON0, y1], [LON0, LAT0]]
    return {"type": "Polygon", "coordinates": [ring]}


@contextmanager
def _pg_database() -> Iterator[str | None]:
    try:
        import psycopg

        admin = psycopg.connect("postgresql://postgres@127.0.0.1:5432/test", autocommit=True)
    except Exception:
        yield None
        return
    name = f"agbot_bench_{uuid.uuid4().hex[:10]}"
    admin.execute(f'CREATE DATABASE "{name}"')
    try:
        yield f"{PG}/{name}"
    finally:
        admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        admin.close()


@contextmanager
def _server(db_url: str | None, tmp: Path) -> Iterator[tuple[httpx2.Client, ZenohEndpoints, str]]:
    """The server process; (an API client with a farmer's token, how vehicle v1 joins its
    router, the farm)."""
    port, zenoh = free_port(), f"tcp/127.0.0.1:{free_port()}"
    admin = secrets.token_urlsafe(32)
    cmd = [AGBOT, "server", "--data-dir", str(tmp), "--port", str(port), "--zenoh-listen", zenoh]
    if db_url is not None:
        cmd += ["--db", db_url]
    env = {**os.environ, "AGBOT_ADMIN_TOKEN": admin}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        api = httpx2.Client(base_url=f"http://127.0.0.1:{port}", timeout=30.0)
        for _ in range(300):
            try:
                if api.get("/api/v1/health").status_code == 200:
                    break
            except httpx2.TransportError:
                time.sleep(0.1)
        ah = {"Authorization": f"Bearer {admin}"}
        user = {"username": "bench", "password": "bench password 1"}
        r = api.post("/api/v1/users", json=user, headers=ah)
        assert r.status_code == 201, r.text
        v = api.post("/api/v1/vehicles", json={"id": "v1"}, headers=ah)
        assert v.status_code == 201, v.text
        tok = api.post("/api/v1/auth/token", data=user)
        assert tok.status_code == 200, tok.text
        api.headers["Authorization"] = f"Bearer {tok.json()['access_token']}"
        vehicle = ZenohEndpoints(
            mode="client",
            connect=[zenoh],
            user=v.json()["zenoh_user"],
            password=v.json()["zenoh_password"],
        )
        yield api, vehicle, "farm"
        api.close()
    finally:
        proc.terminate()
        proc.wait(20)


def _job(api: httpx2.Client, *, vehicle: str | None = None) -> str:
    f = api.post("/api/v1/fields", json={"name": "b", "boundary": _rectangle(40, 60)}).json()
    body = {"field_id": f["id"], "row_spacing": 0.5, "sowing_direction_deg": 0.0,
            "headland_m": 4.0, "vehicle_id": vehicle}  # fmt: skip
    r = api.post("/api/v1/jobs", json=body)
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def _pcts(xs: list[float]) -> dict[str, float]:
    q = statistics.quantiles(xs, n=100)
    return {"p50_ms": round(statistics.median(xs) * 1e3, 2), "p99_ms": round(q[98] * 1e3, 2)}


def get_job_latency(api: httpx2.Client) -> dict[str, Any]:
    job = _job(api)
    for _ in range(50):
        api.get(f"/api/v1/jobs/{job}")
    lat = []
    for _ in range(500):
        t0 = time.perf_counter()
        r = api.get(f"/api/v1/jobs/{job}")
        lat.append(time.perf_counter() - t0)
        assert r.status_code == 200
    return {"requests": len(lat), **_pcts(lat)}


def sse_fanout(api: httpx2.Client, vehicle: ZenohEndpoints, farm: str) -> dict[str, Any]:
    job = _job(api, vehicle="v1")
    session = ZenohLink(vehicle)
    link = AgentLink(session, VehicleKeys(farm, "v1"))
    # connected (a heartbeat), so that the job may start
    assert link.heartbeat(Heartbeat(t=0.0, mode="idle", uptime_s=0.0)) is not None
    assert api.post(f"/api/v1/jobs/{job}/commands", json={"command": "start"}).status_code == 200
    lat: list[float] = []
    counts = [0] * CLIENTS
    lock = threading.Lock()
    token = str(api.headers["Authorization"]).split()[1]
    url = f"{str(api.base_url).rstrip('/')}/api/v1/jobs/{job}/events?access_token={token}"
    ready = threading.Barrier(CLIENTS + 1)

    def client(k: int) -> None:
        try:
            stream(k)
        except BaseException:
            ready.abort()  # the bench fails rather than waits
            raise

    def stream(k: int) -> None:
        with httpx2.Client(timeout=60.0) as c, c.stream("GET", url) as r:
            ready.wait(30)
            kind = ""
            for line in r.iter_lines():
                if line.startswith("event: "):
                    kind = line[7:]
                elif line.startswith("data: ") and kind == "telemetry":
                    t = json.loads(line[6:])["t"]
                    with lock:
                        lat.append(time.time() - t)
                        counts[k] += 1

    threads = [threading.Thread(target=client, args=(k,), daemon=True) for k in range(CLIENTS)]
    for th in threads:
        th.start()
    ready.wait(30)
    n = int(STREAM_S * RATE_HZ)
    t0 = time.perf_counter()
    for k in range(n):
        while time.perf_counter() < t0 + k / RATE_HZ:
            time.sleep(0.001)
        link.publish(
            Telemetry(
                t=time.time(), mode="running", seq=0, x=k * 0.1, y=0.0, theta=0.0, speed=1.0,
                beta=(0.0,) * 4, phidot=(4.0,) * 4, torque=(1.0,) * 4, kd=20.0, p_i=0.0,
                gps_ok=True, position_sigma=0.01,
            )
        )  # fmt: skip
    time.sleep(1.0)
    api.post(f"/api/v1/jobs/{job}/commands", json={"command": "abort"})  # ends the streams
    for th in threads:
        th.join(10)
    link.close()
    session.close()
    return {
        "clients": CLIENTS,
        "published": n,
        "delivered_share": round(sum(counts) / (n * CLIENTS), 3),
        "min_per_client": min(counts),
        **_pcts(lat),
    }


def whole_job(*, ha: float = 2.0, speed: float = 40.0) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        field = Path(tmp) / "field.geojson"
        field.write_text(json.dumps(_rectangle(100.0, ha * 1e4 / 100.0)))
        out = Path(tmp) / "run"
        t0 = time.perf_counter()
        code = run_demo(
            DemoOptions(
                out=out, field=field, http_port=free_port(), viz_port=free_port(),
                base_viz_port=free_port(), speed=speed, exit_when_done=True,
                sampling={"spacing_m": 20.0, "every_lanes": 4}, timeout_s=7200.0,
            ),
            report=lambda _: None,
        )  # fmt: skip
        wall = time.perf_counter() - t0
        loop = json.loads((out / "vehicle" / "loop.json").read_text())
        return {
            "ha": ha,
            "completed": code == 0,
            "wall_s": round(wall, 1),
            "simulated_s": loop["simulated_s"],
            "photos": loop["photos"],
            "requested_speed": speed,
            "achieved_speed": round(loop["simulated_s"] / max(loop["wall_s"], 1e-9), 1),
        }


def run(*, job: bool = True) -> dict[str, Any]:
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp, _pg_database() as pg:
        for name, url in (("sqlite", None), ("postgresql", pg)):
            if name == "postgresql" and pg is None:
                out[name] = {"skipped": "no PostgreSQL at 127.0.0.1:5432"}
                continue
            with _server(url, Path(tmp) / name) as (api, vehicle, farm):
                out[name] = {
                    "get_job": get_job_latency(api),
                    "sse": sse_fanout(api, vehicle, farm),
                }
    if job:
        out["job"] = whole_job()
    return out


def report(r: dict[str, Any]) -> str:
    lines = ["base station on loopback (server process, uvicorn):"]
    for db in ("sqlite", "postgresql"):
        d = r[db]
        if "skipped" in d:
            lines.append(f"  {db}: skipped ({d['skipped']})")
            continue
        g, s = d["get_job"], d["sse"]
        lines.append(
            f"  {db:10s} GET /jobs/{{id}} p50 {g['p50_ms']:.2f} ms, p99 {g['p99_ms']:.2f} ms; "
            f"SSE to {s['clients']} clients at {RATE_HZ:g} Hz: p50 {s['p50_ms']:.1f} ms, "
            f"p99 {s['p99_ms']:.1f} ms, {100 * s['delivered_share']:.1f} % delivered "
            f"(fewest {s['min_per_client']}/{s['published']})"
        )
    if "job" in r:
        j = r["job"]
        lines.append(
            f"  a {j['ha']:g} ha job end to end: {'done' if j['completed'] else 'NOT done'} in "
            f"{j['wall_s']:.0f} s wall for {j['simulated_s']:.0f} simulated s "
            f"({j['achieved_speed']:g}x of {j['requested_speed']:g}x asked), {j['photos']} photos"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run(job="--skip-job" not in sys.argv)))
