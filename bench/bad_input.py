"""Issue 15's bad input against a whole base station (tests/helpers/bad_input.py's cases, on
SQLite and, where it answers, PostgreSQL): how many cases, how many answered 5xx (goal 0),
the slowest (goal under 10 s), and the process's peak memory; then 40 logins at once (the
hash slots refuse the excess quickly) and how long `/health` took meanwhile.

Run: .venv/bin/python -m bench.bad_input
"""

from __future__ import annotations

import resource
import statistics
import tempfile
import threading
import time
import uuid
from pathlib import Path
from typing import Any

from fastapi.testclient import TestClient

from server.app import create_app
from server.core.config import Settings
from tests.helpers.bad_input import CASES, make_world, request_of
from vehicle_agent.sim.harness import free_port

PG_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/test"
ADMIN = "bench-admin-token-" + uuid.uuid4().hex
LOGINS = 40


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: kB


def _settings(tmp: Path, url: str) -> Settings:
    return Settings(
        data_dir=tmp / "data", db_url=url, zenoh_listen=[f"tcp/127.0.0.1:{free_port()}"],
        admin_token=ADMIN, secret_key="b" * 48, max_upload_mb=8,
    )  # fmt: skip


def _cases(c: TestClient, tmp: Path) -> list[dict[str, Any]]:
    h = {"Authorization": f"Bearer {ADMIN}"}
    w = make_world(c, h, tmp)
    rows = []
    for case in CASES:
        method, path, kw = request_of(case, w, h)  # its files made before the clock starts
        t0 = time.perf_counter()
        try:
            status = c.request(method, path, **kw).status_code
        except Exception as e:  # TestClient re-raises what the server raised: a 500
            status, case_error = 500, repr(e)[:80]
        else:
            case_error = ""
        rows.append({"name": case.name, "status": status, "s": time.perf_counter() - t0,
                     "error": case_error})  # fmt: skip
    return rows


def _logins(c: TestClient) -> dict[str, Any]:
    """LOGINS wrong-password logins at once, and /health asked meanwhile."""
    statuses: list[int] = []
    lock = threading.Lock()

    def login(i: int) -> None:
        r = c.post("/api/v1/auth/token", data={"username": f"u{i}", "password": "wrong-one"})
        with lock:
            statuses.append(r.status_code)

    threads = [threading.Thread(target=login, args=(i,)) for i in range(LOGINS)]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    health = []
    while any(t.is_alive() for t in threads):
        h0 = time.perf_counter()
        c.get("/api/v1/health")
        health.append(time.perf_counter() - h0)
    for t in threads:
        t.join()
    return {"wall_s": time.perf_counter() - t0, "statuses": sorted(statuses),
            "health_max_s": max(health, default=0.0),
            "health_median_s": statistics.median(health) if health else 0.0}  # fmt: skip


def _databases() -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = [("sqlite", None)]
    try:
        import psycopg

        admin = psycopg.connect(PG_URL.replace("postgresql+psycopg", "postgresql"), autocommit=True)
    except Exception as e:
        print(f"  (no PostgreSQL: {e})")
        return out
    out.append(("postgresql", admin))
    return out


def run() -> dict[str, Any]:
    base = _rss_mb()
    results: dict[str, Any] = {"rss_start_mb": base, "dbs": {}}
    for kind, admin in _databases():
        with tempfile.TemporaryDirectory() as d:
            tmp = Path(d)
            url = f"sqlite:///{tmp / 'agbot.db'}"
            name = None
            if admin is not None:
                name = f"agbot_bench_{uuid.uuid4().hex[:10]}"
                admin.execute(f'CREATE DATABASE "{name}"')
                url = PG_URL.rsplit("/", 1)[0] + f"/{name}"
            try:
                with TestClient(create_app(_settings(tmp, url))) as c:
                    rows = _cases(c, tmp)
                    logins = _logins(c)
            finally:
                if admin is not None:
                    admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
            results["dbs"][kind] = {"rows": rows, "logins": logins}
    results["rss_peak_mb"] = _rss_mb()
    return results


def report(res: dict[str, Any]) -> str:
    lines = ["bad input (issue 15), every case against a whole base station:"]
    for kind, r in res["dbs"].items():
        rows = r["rows"]
        bad = [x for x in rows if x["status"] >= 500]
        slow = max(rows, key=lambda x: x["s"])
        lines.append(
            f"  {kind}: {len(rows)} cases, {len(bad)} answered 5xx (goal 0); slowest "
            f"{slow['s']:.2f} s ({slow['name']}, goal < 10 s); median "
            f"{statistics.median(x['s'] for x in rows) * 1e3:.0f} ms"
        )
        lines.extend(f"    5xx: {x['name']} {x['error']}" for x in bad)
        lg = r["logins"]
        counts = {s: lg["statuses"].count(s) for s in sorted(set(lg["statuses"]))}
        lines.append(
            f"    {LOGINS} logins at once: {lg['wall_s']:.2f} s, answers {counts}; /health "
            f"meanwhile median {lg['health_median_s'] * 1e3:.0f} ms, max "
            f"{lg['health_max_s'] * 1e3:.0f} ms"
        )
    lines.append(
        f"  peak memory (process RSS): {res['rss_peak_mb']:.0f} MB, "
        f"{res['rss_peak_mb'] - res['rss_start_mb']:.0f} MB over the start"
    )
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run()))
