"""`agbot demo`: the whole system on one machine, on its embedded defaults.

The base station (`agbot server`: SQLite in the data directory, an embedded Zenoh router)
and a simulated vehicle (`agbot agent --platform sim`, with its viser 3D view) run as two
processes talking over Zenoh, as on a farm. The demo plays the farmer through the REST API:
a demo user, the demo plot, a vehicle, a job planned and started; then it shows the job's
progress until it is done, saves the weed map in its three formats and keeps both processes
serving (Ctrl-C stops them) unless told to exit.
"""

from __future__ import annotations

import dataclasses
import json
import os
import secrets
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx2

from vehicle_agent.sim.harness import free_port

DEMO_USER = "demo"
DEMO_VEHICLE = "sim01"
# this Python's agbot, wherever it is installed (a --target install has no script beside
# it); -P: not shadowed by what the working directory holds
AGBOT = (sys.executable, "-P", "-m", "agbot")


class DemoError(Exception):
    """The demo could not go on: the message says why."""


@dataclass(frozen=True)
class DemoOptions:
    out: Path
    field: Path
    http_port: int = 8000
    viz_port: int = 8081  # the vehicle's own view
    base_viz_port: int = 8082  # the base station's
    speed: float = 10.0  # simulated seconds per wall second
    exit_when_done: bool = False
    timeout_s: float = 1800.0
    # a photo every 5 m of every lane: a map worth looking at on a small plot
    sampling: dict[str, float] = dataclasses.field(
        default_factory=lambda: {"spacing_m": 5.0, "every_lanes": 1}
    )


def _free(port: int) -> int:
    """`port` if nothing listens there, else a free one."""
    import socket

    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
            return port
        except OSError:
            return free_port()


def _wait_healthy(api: httpx2.Client, proc: subprocess.Popen[bytes], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise DemoError(f"the server exited with code {proc.returncode}")
        try:
            if api.get("/api/v1/health").status_code == 200:
                return
        except httpx2.TransportError:
            pass
        time.sleep(0.2)
    raise DemoError(f"the server did not answer within {timeout_s:g} s")


def _wait_connected(
    api: httpx2.Client,
    h: dict[str, str],
    vehicle: str,
    proc: subprocess.Popen[bytes],
    timeout_s: float,
) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise DemoError(f"the vehicle's agent exited with code {proc.returncode}")
        got = _ok(api.get("/api/v1/vehicles", headers=h))
        if any(v["id"] == vehicle and v["connected"] for v in got):
            return
        time.sleep(0.2)
    raise DemoError(f"vehicle {vehicle} did not connect within {timeout_s:g} s")


def _ok(r: httpx2.Response, *also: int) -> Any:
    if r.status_code >= 400 and r.status_code not in also:
        raise DemoError(f"{r.request.method} {r.request.url.path}: {r.status_code} {r.text}")
    return r.json() if r.content else None


def _password(out: Path) -> str:
    """The demo user's password: made once, kept beside the data (the user stays)."""
    path = out / "demo_password"
    if not path.exists():
        # 0600 from the start: never readable by others, not even for a moment
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(secrets.token_urlsafe(12))
    return path.read_text().strip()


def _stop_on_sigterm(signum: int, frame: object) -> None:
    raise KeyboardInterrupt  # SIGTERM stops the demo as Ctrl-C does: its children with it


def run_demo(opts: DemoOptions, *, report: Callable[[str], None] = print) -> int:
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _stop_on_sigterm)
    out = opts.out
    out.mkdir(parents=True, exist_ok=True)
    http_port, viz_port = _free(opts.http_port), _free(opts.viz_port)
    base_viz = _free(opts.base_viz_port)
    zenoh_ep = f"tcp/127.0.0.1:{free_port()}"
    admin = secrets.token_urlsafe(24)
    env = {**os.environ, "AGBOT_ADMIN_TOKEN": admin, "PYTHONUNBUFFERED": "1"}
    server_log = (out / "server.log").open("ab")
    agent_log = (out / "vehicle.log").open("ab")
    procs: list[subprocess.Popen[bytes]] = []
    try:
        server = subprocess.Popen(
            [*AGBOT, "server", "--data-dir", str(out / "base"), "--port", str(http_port),
             "--zenoh-listen", zenoh_ep, "--viser-port", str(base_viz)],
            env=env, stdout=server_log, stderr=subprocess.STDOUT,
        )  # fmt: skip
        procs.append(server)
        base = f"http://127.0.0.1:{http_port}"
        with httpx2.Client(base_url=base, timeout=30.0) as api:
            _wait_healthy(api, server, 60.0)
            job, password, vehicle = _set_up(api, admin, opts, out)
            h = {"Authorization": f"Bearer {_login(api, password)}"}
            report(f"agbot demo: base station {base}/ (API docs {base}/docs), Zenoh {zenoh_ep}")
            report(f"  the base station's 3D view of its running jobs: http://127.0.0.1:{base_viz}")
            report(f"  log in as {DEMO_USER!r} with password {password!r}")
            report(
                f"  job {job['id']}: {job['legs_total']} legs, {job['stats']['samples']} samples "
                f"on {opts.field.name}"
            )
            mission = out / "mission.json"
            mission.write_text(api.get(f"/api/v1/jobs/{job['id']}/plan", headers=h).text)
            agent = subprocess.Popen(
                [*AGBOT, "agent", "--connect", zenoh_ep, "--farm", "farm",
                 "--vehicle", DEMO_VEHICLE, "--data-dir", str(out / "vehicle"),
                 "--zenoh-user", vehicle["zenoh_user"],
                 "--speed", f"{opts.speed:g}", "--keep-serving",
                 "--viz", "--viz-port", str(viz_port)],
                env={**env, "AGBOT_ZENOH_PASSWORD": vehicle["zenoh_password"]},
                stdout=agent_log, stderr=subprocess.STDOUT,
            )  # fmt: skip
            procs.append(agent)
            report(f"  simulated vehicle {DEMO_VEHICLE} at {opts.speed:g}x real time; "
                   f"its own 3D view http://127.0.0.1:{viz_port}")  # fmt: skip
            # the base sends out only a vehicle that is there (it heartbeats while it waits)
            _wait_connected(api, h, DEMO_VEHICLE, agent, 60.0)
            _ok(
                api.post(f"/api/v1/jobs/{job['id']}/commands", json={"command": "start"}, headers=h)
            )
            stop_alerts = threading.Event()
            alerts = threading.Thread(
                target=_print_alerts, args=(base, h, report, stop_alerts), daemon=True
            )
            alerts.start()
            try:
                status = _follow(api, h, job["id"], procs, opts.timeout_s, report)
            except BaseException:
                stop_alerts.set()
                raise
            if status != "done":
                report(f"agbot demo: the job ended {status}; logs in {out}")
                return 1
            _save_maps(api, h, job["id"], out, report)
            if opts.exit_when_done:
                stop_alerts.set()
                return 0
            report(
                f"  the base station goes on serving, and {DEMO_VEHICLE} stays connected, "
                "waiting for its next job: plan one in the browser and press Start"
            )
            report(
                f"  another vehicle: log in as {DEMO_USER!r} (an admin), Vehicles > Register a "
                "vehicle; the page shows the `agbot agent ...` command to run with its "
                "credentials (add --platform hardware on a real one)"
            )
            report("  alerts are printed here as they come; Ctrl-C stops everything")
            while server.poll() is None:
                time.sleep(0.5)
            return 0
    except KeyboardInterrupt:
        report("\nagbot demo: stopping")
        return 0
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in reversed(procs):
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
        server_log.close()
        agent_log.close()


def _print_alerts(
    base: str, h: dict[str, str], report: Callable[[str], None], stop: threading.Event
) -> None:
    """Each running job's alerts as they come (its event stream, one job at a time), until
    `stop`: the demo's terminal shows what stops a vehicle, not only the browser."""
    seen: set[tuple[str, str]] = set()
    with httpx2.Client(base_url=base, timeout=httpx2.Timeout(10.0, read=None)) as api:
        while not stop.wait(1.0):
            try:
                jobs = api.get("/api/v1/jobs", headers=h).json()
                out = [j for j in jobs if j["status"] in ("running", "paused")]
                if not out:
                    continue
                job = out[0]
                with api.stream("GET", f"/api/v1/jobs/{job['id']}/events", headers=h) as r:
                    kind = ""
                    for line in r.iter_lines():
                        if stop.is_set():
                            return
                        if line.startswith("event: "):
                            kind = line[7:]
                        elif line.startswith("data: ") and kind == "alert":
                            a = json.loads(line[6:])
                            key = (job["id"], f"{a.get('t')} {a['kind']} {a['detail']}")
                            if key not in seen:  # a stream opened again sends its backlog
                                seen.add(key)
                                report(f"  ALERT {job['name']}: {a['kind']}: {a['detail']}")
            except (httpx2.TransportError, ValueError, KeyError):
                continue  # the server is stopping, or between jobs


def _login(api: httpx2.Client, password: str) -> str:
    r = api.post("/api/v1/auth/token", data={"username": DEMO_USER, "password": password})
    return str(_ok(r)["access_token"])


def _set_up(
    api: httpx2.Client, admin: str, opts: DemoOptions, out: Path
) -> tuple[dict[str, Any], str, dict[str, Any]]:
    """The demo user, vehicle (with its Zenoh credentials), field and a planned job with the
    vehicle (the user and the vehicle stay across runs)."""
    ah = {"Authorization": f"Bearer {admin}"}
    password = _password(out)
    _ok(
        # an admin: the farmer trying the demo may register another vehicle in the UI
        api.post(
            "/api/v1/users",
            json={"username": DEMO_USER, "password": password, "role": "admin"},
            headers=ah,
        ),
        409,
    )
    r = api.post("/api/v1/vehicles", json={"id": DEMO_VEHICLE, "name": "Simulated"}, headers=ah)
    if r.status_code == 409:  # registered by an earlier run: its password is not kept
        r = api.post(f"/api/v1/vehicles/{DEMO_VEHICLE}/credentials", headers=ah)
    vehicle = _ok(r)
    h = {"Authorization": f"Bearer {_login(api, password)}"}
    try:
        data = opts.field.read_bytes()
    except OSError as e:
        raise DemoError(f"--field {opts.field}: {e.strerror}") from None
    fld = _ok(
        api.post(
            "/api/v1/fields/import",
            files={"file": (opts.field.name, data)},
            data={"name": opts.field.stem},
            headers=h,
        )
    )
    job = _ok(
        api.post(
            "/api/v1/jobs",
            json={
                "field_id": fld["id"], "row_spacing": 0.5, "sowing_direction_deg": 0.0,
                "headland_m": 4.0, "sampling": opts.sampling,
                "speed": 1.0, "vehicle_id": DEMO_VEHICLE,
            },
            headers=h,
        )
    )  # fmt: skip
    return job, password, vehicle


def _follow(
    api: httpx2.Client,
    h: dict[str, str],
    job_id: str,
    procs: list[subprocess.Popen[bytes]],
    timeout_s: float,
    report: Callable[[str], None],
) -> str:
    """Progress lines until the job ends; its final status."""
    deadline = time.monotonic() + timeout_s
    said: str | None = None
    said_tenth = -1
    while time.monotonic() < deadline:
        job = _ok(api.get(f"/api/v1/jobs/{job_id}", headers=h))
        # a line per tenth of the job, and at every change of status
        tenth = 10 * job["legs_done"] // max(job["legs_total"], 1)
        line = f"  {job['status']}: leg {job['legs_done']}/{job['legs_total']}"
        if said is None or not said.startswith(f"  {job['status']}:") or tenth != said_tenth:
            said_tenth = tenth
            report(line)
            said = line
        if job["status"] in ("done", "aborted", "failed"):
            return str(job["status"])
        if any(p.poll() is not None for p in procs) and job["status"] != "done":
            time.sleep(2.0)  # the base may not have seen the end yet
            job = _ok(api.get(f"/api/v1/jobs/{job_id}", headers=h))
            if job["status"] != "done":
                return f"{job['status']} (a process exited)"
        time.sleep(1.0)
    return "unfinished (timed out)"


def _save_maps(
    api: httpx2.Client, h: dict[str, str], job_id: str, out: Path, report: Callable[[str], None]
) -> None:
    photos = _ok(api.get(f"/api/v1/jobs/{job_id}/photos", headers=h))
    names = {"weedmap": "weedmap.geojson", "weedmap.tif": "weedmap.tif",
             "weedmap.isoxml.zip": "weedmap.isoxml.zip"}  # fmt: skip
    for route, name in names.items():
        r = api.get(f"/api/v1/jobs/{job_id}/{route}", headers=h)
        if r.status_code != 200:
            raise DemoError(f"GET {r.request.url.path}: {r.status_code} {r.text}")
        (out / name).write_bytes(r.content)
    from geo import Projector
    from protocol.mission import Mission

    frame = Mission.model_validate_json((out / "mission.json").read_text()).frame
    proj = Projector.from_frame(frame)
    at = [proj.point_to_wgs84(float(p["x"]), float(p["y"])) for p in photos]
    plot_weed_map(json.loads((out / "weedmap.geojson").read_text()), at, out / "weedmap.png")
    report(
        f"  done: {len(photos)} photos analysed; weed map {out / 'weedmap.png'} "
        f"(data: weedmap.geojson, weedmap.tif, weedmap.isoxml.zip)"
    )


def plot_weed_map(fc: dict[str, Any], photos: list[tuple[float, float]], path: Path) -> None:
    """The weed map's cells (a GeoJSON FeatureCollection) coloured by weed cover, and its
    uncertainty beside them; `photos`: where they were taken, (lon, lat) each."""
    import math

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    cells = [f for f in fc["features"] if f["geometry"]["type"] == "Polygon"]
    if not cells:
        return
    lat0 = cells[0]["geometry"]["coordinates"][0][0][1]
    kx = 111_320.0 * math.cos(math.radians(lat0))
    lon0 = cells[0]["geometry"]["coordinates"][0][0][0]

    def metres(lon: float, lat: float) -> tuple[float, float]:
        return ((lon - lon0) * kx, (lat - lat0) * 111_320.0)

    polys = [[metres(*pt) for pt in f["geometry"]["coordinates"][0]] for f in cells]
    cover = [sum(f["properties"]["cover_pct"].values()) for f in cells]
    sigma = [f["properties"]["uncertainty_pct"] for f in cells]
    xs = [x for poly in polys for x, _ in poly]
    ys = [y for poly in polys for _, y in poly]
    aspect = (max(xs) - min(xs)) / max(max(ys) - min(ys), 1e-9)
    fig, axes = plt.subplots(1, 2, figsize=(min(2 * (5.0 * aspect + 1.6), 16.0), 6.0), sharey=True)
    for ax, values, title, cmap in (
        (axes[0], cover, "weed cover [%]", "YlOrRd"),
        (axes[1], sigma, "uncertainty [%]", "Greys"),
    ):
        pc = PolyCollection(polys, array=values, cmap=cmap, edgecolors="none")
        ax.add_collection(pc)
        ax.autoscale()
        ax.set_aspect("equal")
        ax.set_xlabel("east [m]")
        ax.set_title(title)
        fig.colorbar(pc, ax=ax, shrink=0.8)
        pts = [metres(lon, lat) for lon, lat in photos]
        if pts:
            ax.plot(*zip(*pts, strict=True), "k.", ms=3, label="photos")
    axes[0].set_ylabel("north [m]")
    axes[0].legend(loc="upper right", fontsize=8)
    fig.suptitle(f"weed map: {fc['properties'].get('samples', len(photos))} samples, "
                 f"{fc['properties'].get('cell_m', '?')} m cells")  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
