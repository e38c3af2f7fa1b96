"""The base station under load (issue 15), the server as its own process (`agbot server`),
SQLite (a file) and PostgreSQL (127.0.0.1:5432, a database of its own) side by side:

- `GET /jobs` by 50 clients, each on its own keep-alive connection, plus 20 event streams
  (`GET /jobs/{id}/events`) for 30 s, with three 10 ha jobs stored: p50/p99 and errors, and
  `/health` p99 meanwhile (polled at 20 Hz). Goals: p99 <= 200 ms, no errors, `/health` p99
  <= 100 ms.
- `/health` p99 while 15 expensive previews (50 ha, coverage) arrive at once: each is planned
  (2 workers), queued (4) or refused with 503 + Retry-After. Goal <= 100 ms.

`python -m bench.load [--quick]`: --quick is a smoke run of a few seconds (SQLite, one small
job, 5 clients, 2 streams, 2 s, 3 previews).
"""

from __future__ import annotations

import argparse
import os
import secrets
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx2

from bench.base_station import _pg_database, _rectangle
from vehicle_agent.sim.harness import free_port

AGBOT = str(Path(sys.executable).with_name("agbot"))


@dataclass(frozen=True)
class Load:
    clients: int = 50
    streams: int = 20
    seconds: float = 30.0
    jobs: int = 3
    job_m: tuple[float, float] = (400.0, 250.0)  # 10 ha
    previews: int = 15
    preview_m: tuple[float, float] = (1000.0, 500.0)  # 50 ha
    databases: tuple[str, ...] = ("sqlite", "postgresql")


QUICK = Load(clients=5, streams=2, seconds=2.0, jobs=1, job_m=(60.0, 40.0), previews=3,
             preview_m=(200.0, 100.0), databases=("sqlite",))  # fmt: skip


def _pcts(xs: list[float]) -> dict[str, float]:
    if not xs:
        return {"n": 0, "p50_ms": float("nan"), "p99_ms": float("nan")}
    q = statistics.quantiles(xs, n=100) if len(xs) > 1 else [xs[0]] * 99
    return {"n": len(xs), "p50_ms": round(statistics.median(xs) * 1e3, 1),
            "p99_ms": round(q[98] * 1e3, 1)}  # fmt: skip


@contextmanager
def _server(db_url: str | None, tmp: Path) -> Iterator[tuple[str, str]]:
    """The server process: (its base URL, an admin token)."""
    port = free_port()
    token = secrets.token_urlsafe(32)  # the server refuses one under 32 characters
    cmd = [AGBOT, "server", "--data-dir", str(tmp), "--port", str(port),
           "--zenoh-listen", f"tcp/127.0.0.1:{free_port()}"]  # fmt: skip
    if db_url is not None:
        cmd += ["--db", db_url]
    env = {**os.environ, "AGBOT_ADMIN_TOKEN": token}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    base = f"http://127.0.0.1:{port}/api/v1"
    try:
        with httpx2.Client(timeout=5.0) as c:
            for _ in range(600):
                try:
                    if c.get(f"{base}/health").status_code == 200:
                        break
                except httpx2.TransportError:
                    time.sleep(0.1)
        yield base, token
    finally:
        proc.terminate()
        proc.wait(20)


def _seed(api: httpx2.Client, load: Load) -> tuple[list[str], str]:
    """`load.jobs` planned jobs on a field of `load.job_m`, and a field for the previews."""
    f = api.post("/fields", json={"name": "jobs", "boundary": _rectangle(*load.job_m)})
    assert f.status_code == 201, f.text
    body = {"field_id": f.json()["id"], "row_spacing": 0.5, "sowing_direction_deg": 0.0,
            "headland_m": 6.0, "mode": "coverage"}  # fmt: skip
    jobs = []
    for _ in range(load.jobs):
        r = api.post("/jobs", json=body, timeout=120.0)
        assert r.status_code == 201, r.text
        jobs.append(str(r.json()["id"]))
    big = api.post("/fields", json={"name": "big", "boundary": _rectangle(*load.preview_m)})
    assert big.status_code == 201, big.text
    return jobs, str(big.json()["id"])


class _Prober(threading.Thread):
    """`/health` at 20 Hz on its own connection until stopped: the latencies."""

    def __init__(self, base: str) -> None:
        super().__init__(daemon=True)
        self.base, self.errors = base, 0
        self.lat: list[float] = []
        self.stop = threading.Event()

    def run(self) -> None:
        with httpx2.Client(timeout=30.0) as c:
            while not self.stop.wait(0.05):
                t0 = time.perf_counter()
                try:
                    ok = c.get(f"{self.base}/health").status_code == 200
                except httpx2.HTTPError:
                    ok = False
                self.lat.append(time.perf_counter() - t0)
                self.errors += not ok


def _threads(n: int, target: Callable[[int], None]) -> list[threading.Thread]:
    ts = [threading.Thread(target=target, args=(k,), daemon=True) for k in range(n)]
    for t in ts:
        t.start()
    return ts


def list_under_load(base: str, token: str, jobs: list[str], load: Load) -> dict[str, Any]:
    headers = {"Authorization": f"Bearer {token}"}
    lat: list[float] = []
    errors: list[str] = []
    lock = threading.Lock()
    up = threading.Semaphore(0)
    done = threading.Event()
    clients: list[httpx2.Client] = []  # the streams', closed at the end to stop them
    end = [0.0]

    def poll(_: int) -> None:
        with httpx2.Client(timeout=60.0, headers=headers) as c:
            while time.monotonic() < end[0]:
                t0 = time.perf_counter()
                try:
                    r = c.get(f"{base}/jobs")
                    bad = None if r.status_code == 200 else str(r.status_code)
                except httpx2.HTTPError as e:
                    bad = type(e).__name__
                with lock:
                    lat.append(time.perf_counter() - t0)
                    if bad is not None:
                        errors.append(bad)

    def stream(k: int) -> None:
        url = f"{base}/jobs/{jobs[k % len(jobs)]}/events"
        c = httpx2.Client(timeout=httpx2.Timeout(60.0, read=None), headers=headers)
        with lock:
            clients.append(c)
        try:
            with c.stream("GET", url) as r:
                if r.status_code != 200:
                    raise RuntimeError(f"events: {r.status_code}")
                up.release()
                for _line in r.iter_lines():
                    pass
        except Exception as e:  # closed at the end: that is no error
            if not done.is_set():
                with lock:
                    errors.append(f"stream {type(e).__name__}")
                up.release()

    probe = _Prober(base)
    probe.start()
    streams = _threads(load.streams, stream)
    for _ in range(load.streams):
        up.acquire(timeout=30)
    end[0] = time.monotonic() + load.seconds
    for t in _threads(load.clients, poll):
        t.join(load.seconds + 60)
    done.set()
    for c in clients:
        c.close()
    for t in streams:
        t.join(10)
    probe.stop.set()
    probe.join()
    return {
        "get_jobs": _pcts(lat),
        "errors": len(errors) + probe.errors,
        "error_kinds": sorted(set(errors)),
        "health": _pcts(probe.lat),
    }


def previews_at_once(base: str, token: str, field_id: str, load: Load) -> dict[str, Any]:
    headers = {"Authorization": f"Bearer {token}"}
    body = {"field_id": field_id, "row_spacing": 0.5, "sowing_direction_deg": 0.0,
            "headland_m": 6.0, "mode": "coverage"}  # fmt: skip
    codes: list[int] = []
    retry_after: list[str] = []
    lock = threading.Lock()
    go = threading.Barrier(load.previews)

    def preview(_: int) -> None:
        with httpx2.Client(timeout=300.0, headers=headers) as c:
            go.wait(30)
            r = c.post(f"{base}/jobs/preview", json=body)
            with lock:
                codes.append(r.status_code)
                if r.status_code == 503:
                    retry_after.append(r.headers.get("Retry-After", ""))

    probe = _Prober(base)
    probe.start()
    t0 = time.perf_counter()
    for t in _threads(load.previews, preview):
        t.join(300)
    wall = time.perf_counter() - t0
    time.sleep(0.5)
    probe.stop.set()
    probe.join()
    return {
        "planned": codes.count(200),
        "refused_503": codes.count(503),
        "other": sorted(c for c in codes if c not in (200, 503)),
        "retry_after_given": all(retry_after),
        "wall_s": round(wall, 2),
        "health": _pcts(probe.lat),
        "health_errors": probe.errors,
    }


def run(load: Load = Load()) -> dict[str, Any]:
    out: dict[str, Any] = {"load": load.__dict__}
    for db in load.databases:
        with tempfile.TemporaryDirectory() as tmp, _pg_database() as pg:
            if db == "postgresql" and pg is None:
                out[db] = {"skipped": "no PostgreSQL at 127.0.0.1:5432"}
                continue
            with _server(pg if db == "postgresql" else None, Path(tmp)) as (base, token):
                auth = {"Authorization": f"Bearer {token}"}
                with httpx2.Client(base_url=base, timeout=60.0, headers=auth) as api:
                    jobs, big = _seed(api, load)
                out[db] = {
                    "list": list_under_load(base, token, jobs, load),
                    "previews": previews_at_once(base, token, big, load),
                }
    return out


def report(res: dict[str, Any]) -> str:
    ld = res["load"]
    lines = [
        f"base station under load: {ld['clients']} clients on GET /jobs + {ld['streams']} event "
        f"streams for {ld['seconds']:g} s, {ld['jobs']} jobs of {ld['job_m'][0]:g} x "
        f"{ld['job_m'][1]:g} m stored; then {ld['previews']} previews of "
        f"{ld['preview_m'][0]:g} x {ld['preview_m'][1]:g} m at once"
    ]
    for db in ld["databases"]:
        r = res[db]
        if "skipped" in r:
            lines.append(f"  {db}: skipped ({r['skipped']})")
            continue
        li, pv = r["list"], r["previews"]
        g, h, ph = li["get_jobs"], li["health"], pv["health"]
        lines.append(
            f"  {db}: GET /jobs p50 {g['p50_ms']:.0f} ms, p99 {g['p99_ms']:.0f} ms over "
            f"{g['n']} requests (goal p99 <= 200 ms), errors {li['errors']}"
            + (f" {li['error_kinds']}" if li["error_kinds"] else "")
            + f"; /health p99 {h['p99_ms']:.0f} ms (goal <= 100 ms)"
        )
        lines.append(
            f"  {db}: previews: {pv['planned']} planned, {pv['refused_503']} refused with 503 "
            f"(Retry-After {'given' if pv['retry_after_given'] else 'MISSING'}), other "
            f"{pv['other']}, in {pv['wall_s']:.1f} s; /health p99 {ph['p99_ms']:.0f} ms "
            f"meanwhile (goal <= 100 ms), errors {pv['health_errors']}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m bench.load")
    ap.add_argument("--quick", action="store_true", help="a smoke run of a few seconds")
    args = ap.parse_args(argv)
    print(report(run(QUICK if args.quick else Load())), flush=True)


if __name__ == "__main__":
    main()
