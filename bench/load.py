"""The base station under load (issue 15), the server as its own process (`agbot server`),
SQLite (a file) and PostgreSQL (127.0.0.1:5432, a database of its own) side by side:

- `GET /jobs` by 50 clients, each on its own keep-alive connection, plus 20 event streams
  (`GET /jobs/{id}/events`) for 30 s, with three 10 ha jobs stored: p50/p99 and errors, and
  `/health` p99 meanwhile (polled at 20 Hz). Goals: p99 <= 200 ms, no errors, `/health` p99
  <= 100 ms.
- `/health` p99 while 15 expensive previews (50 ha, coverage) arrive at once: each is planned
  (2 workers), queued (4) or refused with 503 + Retry-After. Goal <= 100 ms.

The clients run in processes of their own (the pollers, the streams, the `/health` prober),
on keep-alive sockets with a minimal HTTP/1.1 client (`_Http`): on a 2-core machine the load
generator shares the cores with the server, and httpx in 50 threads of one process took 1 to
2.6 ms of CPU a request (the server then 1.6), and its GIL delayed the prober's answers. The
report gives the server's CPU a request and the load generator's, so a run on a busy machine
can still be judged.

`python -m bench.load [--quick]`: --quick is a smoke run of a few seconds (SQLite, one small
job, 5 clients, 2 streams, 2 s, 3 previews).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import secrets
import socket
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
from urllib.parse import urlsplit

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
def _server(db_url: str | None, tmp: Path) -> Iterator[tuple[str, str, int]]:
    """The server process: (its base URL, an admin token, its pid)."""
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
        yield base, token, proc.pid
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


class HttpError(Exception):
    """An answer `_Http` cannot read (no Content-Length, a closed connection)."""


class _Http:
    """GET on one keep-alive connection, HTTP/1.1 by hand: tens of microseconds of CPU a
    request, where the load generator's CPU is taken from the server it measures."""

    def __init__(self, base: str, headers: dict[str, str], *, timeout: float = 60.0) -> None:
        u = urlsplit(base)
        self.addr, self.prefix, self.timeout = (u.hostname or "", u.port or 80), u.path, timeout
        lines = [f"Host: {self.addr[0]}:{self.addr[1]}", *(f"{k}: {v}" for k, v in headers.items())]
        self.head = "".join(f"{line}\r\n" for line in lines)
        self.sock: socket.socket | None = None
        self.buf = b""

    def _send(self, path: str) -> socket.socket:
        if self.sock is None:
            self.sock = socket.create_connection(self.addr, timeout=self.timeout)
            self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.buf = b""
        self.sock.sendall(f"GET {self.prefix}{path} HTTP/1.1\r\n{self.head}\r\n".encode())
        return self.sock

    def _more(self, sock: socket.socket) -> None:
        data = sock.recv(65536)
        if not data:
            raise HttpError("the server closed the connection")
        self.buf += data

    def _head(self, sock: socket.socket) -> tuple[int, dict[bytes, bytes]]:
        while b"\r\n\r\n" not in self.buf:
            self._more(sock)
        head, self.buf = self.buf.split(b"\r\n\r\n", 1)
        first, *lines = head.split(b"\r\n")
        fields = {}
        for line in lines:
            k, _, v = line.partition(b":")
            fields[k.strip().lower()] = v.strip().lower()
        return int(first.split()[1]), fields

    def get(self, path: str) -> tuple[int, bytes]:
        """(status, body); an error closes the connection (the next call opens another)."""
        try:
            sock = self._send(path)
            status, fields = self._head(sock)
            if b"content-length" not in fields:
                raise HttpError("an answer without Content-Length")
            n = int(fields[b"content-length"])
            while len(self.buf) < n:
                self._more(sock)
            body, self.buf = self.buf[:n], self.buf[n:]
            if fields.get(b"connection") == b"close":
                self.close()
            return status, body
        except BaseException:
            self.close()
            raise

    def open_stream(self, path: str) -> socket.socket:
        """A streamed answer's socket, its head read (HttpError unless a 200)."""
        try:
            sock = self._send(path)
            status, _ = self._head(sock)
        except BaseException:
            self.close()
            raise
        if status != 200:
            self.close()
            raise HttpError(f"{path}: {status}")
        return sock

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None


def _cpu_s(pid: int) -> float:
    """A process's CPU time (user + system) so far, from /proc; nan where there is none."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _probe(base: str, ready: Any, stop: Any, out: Any) -> None:
    """`/health` at 20 Hz until `stop` (a process of its own: no other client's GIL delays
    its answers), `ready` set at its first answer: puts its latencies and errors on `out`."""
    http, lat, errors = _Http(base, {}, timeout=30.0), [], []
    http.get("/health")
    ready.set()
    while not stop.wait(0.05):
        t0 = time.perf_counter()
        try:
            status = str(http.get("/health")[0])
        except (OSError, HttpError) as e:
            status = type(e).__name__
        lat.append(time.perf_counter() - t0)
        if status != "200":
            errors.append(f"health {status}")
    http.close()
    out.put({"health": lat, "errors": errors})


def _poll(
    base: str, token: str, clients: int, seconds: float, jobs: int, ready: Any, go: Any, out: Any
) -> None:
    """`clients` threads each on its own connection, `GET /jobs` for `seconds` from `go`
    (`ready` set once this process is up): puts the latencies, the errors (a status other
    than 200, or not the `jobs` jobs) and this process's CPU time on `out`."""
    lat: list[float] = []
    errors: list[str] = []
    lock = threading.Lock()
    ready.set()
    go.wait()
    end = time.monotonic() + seconds

    def client(_: int) -> None:
        http = _Http(base, {"Authorization": f"Bearer {token}"})
        while time.monotonic() < end:
            t0 = time.perf_counter()
            try:
                status, body = http.get("/jobs")
                bad = None if status == 200 else str(status)
                if bad is None and len(json.loads(body)) != jobs:
                    bad = "not the jobs stored"
            except (OSError, HttpError, ValueError) as e:
                bad = type(e).__name__
            with lock:
                lat.append(time.perf_counter() - t0)
                if bad is not None:
                    errors.append(bad)
        http.close()

    cpu0 = time.process_time()
    for t in _threads(clients, client):
        t.join()
    out.put({"get_jobs": lat, "errors": errors, "cpu_s": time.process_time() - cpu0})


def _stream(base: str, token: str, jobs: list[str], n: int, up: Any, stop: Any, out: Any) -> None:
    """`n` event streams over `jobs`, read until `stop`; `up` set once all are open. A
    stream refused, or ended by the server before `stop`, is an error."""
    errors: list[str] = []
    lock = threading.Lock()
    opened = threading.Semaphore(0)

    def stream(k: int) -> None:
        http = _Http(base, {"Authorization": f"Bearer {token}"}, timeout=30.0)
        try:
            sock = http.open_stream(f"/jobs/{jobs[k % len(jobs)]}/events")
            opened.release()
            sock.settimeout(0.2)
            while not stop.is_set():
                try:
                    if not sock.recv(65536):
                        raise HttpError("the stream ended")
                except TimeoutError:
                    pass
        except (OSError, HttpError) as e:
            with lock:
                errors.append(f"stream {type(e).__name__}")
            opened.release()
        finally:
            http.close()

    threads = _threads(n, stream)
    for _ in range(n):
        opened.acquire(timeout=30)
    up.set()
    for t in threads:
        t.join()
    out.put({"errors": errors})


def _threads(n: int, target: Callable[[int], None]) -> list[threading.Thread]:
    ts = [threading.Thread(target=target, args=(k,), daemon=True) for k in range(n)]
    for t in ts:
        t.start()
    return ts


_mp = mp.get_context("spawn")  # no fork of a process with threads


def _start(target: Callable[..., None], *args: Any) -> mp.process.BaseProcess:
    p = _mp.Process(target=target, args=args, daemon=True)
    p.start()
    return p


def list_under_load(base: str, token: str, pid: int, jobs: list[str], load: Load) -> dict[str, Any]:
    out = _mp.Queue()
    streams_up, probe_up, poll_up, go, stop = (_mp.Event() for _ in range(5))
    procs = [
        _start(_stream, base, token, jobs, load.streams, streams_up, stop, out),
        _start(_probe, base, probe_up, stop, out),
        _start(_poll, base, token, load.clients, load.seconds, len(jobs), poll_up, go, out),
    ]
    for up in (streams_up, probe_up, poll_up):
        if not up.wait(120):
            raise RuntimeError("the load generator's processes did not start")
    cpu0, t0 = _cpu_s(pid), time.perf_counter()
    go.set()
    got: dict[str, Any] = dict(out.get(timeout=load.seconds + 120))  # the pollers' first
    wall, cpu = time.perf_counter() - t0, _cpu_s(pid) - cpu0
    stop.set()
    errors = list(got["errors"])
    for _ in range(2):  # the prober's and the streams'
        more = out.get(timeout=60)
        errors += more.pop("errors")
        got.update(more)
    for p in procs:
        p.join(10)
    n = len(got["get_jobs"])
    return {
        "get_jobs": _pcts(got["get_jobs"]),
        "errors": len(errors),
        "error_kinds": sorted(set(errors)),
        "health": _pcts(got["health"]),
        "rate_per_s": round(n / wall, 1),
        "server_cpu_ms": round(cpu / max(n, 1) * 1e3, 2),
        "client_cpu_ms": round(got["cpu_s"] / max(n, 1) * 1e3, 2),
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

    out, up, stop = _mp.Queue(), _mp.Event(), _mp.Event()
    prober = _start(_probe, base, up, stop, out)
    if not up.wait(120):
        raise RuntimeError("the prober did not start")
    t0 = time.perf_counter()
    for t in _threads(load.previews, preview):
        t.join(300)
    wall = time.perf_counter() - t0
    time.sleep(0.5)
    stop.set()
    probe = out.get(timeout=60)
    prober.join(10)
    return {
        "planned": codes.count(200),
        "refused_503": codes.count(503),
        "other": sorted(c for c in codes if c not in (200, 503)),
        "retry_after_given": all(retry_after),
        "wall_s": round(wall, 2),
        "health": _pcts(probe["health"]),
        "health_errors": len(probe["errors"]),
    }


def run(load: Load = Load()) -> dict[str, Any]:
    out: dict[str, Any] = {"load": load.__dict__, "load_average": [os.getloadavg()[0]]}
    for db in load.databases:
        with tempfile.TemporaryDirectory() as tmp, _pg_database() as pg:
            if db == "postgresql" and pg is None:
                out[db] = {"skipped": "no PostgreSQL at 127.0.0.1:5432"}
                continue
            with _server(pg if db == "postgresql" else None, Path(tmp)) as (base, token, pid):
                auth = {"Authorization": f"Bearer {token}"}
                with httpx2.Client(base_url=base, timeout=60.0, headers=auth) as api:
                    jobs, big = _seed(api, load)
                out[db] = {
                    "list": list_under_load(base, token, pid, jobs, load),
                    "previews": previews_at_once(base, token, big, load),
                }
        out["load_average"].append(os.getloadavg()[0])
    return out


def report(res: dict[str, Any]) -> str:
    ld = res["load"]
    lines = [
        f"base station under load: {ld['clients']} clients on GET /jobs + {ld['streams']} event "
        f"streams for {ld['seconds']:g} s, {ld['jobs']} jobs of {ld['job_m'][0]:g} x "
        f"{ld['job_m'][1]:g} m stored; then {ld['previews']} previews of "
        f"{ld['preview_m'][0]:g} x {ld['preview_m'][1]:g} m at once; load average (1 min) "
        + " / ".join(f"{x:.1f}" for x in res["load_average"])
        + " at the start and after each database"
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
            + f"; /health p99 {h['p99_ms']:.0f} ms (goal <= 100 ms); {li['rate_per_s']:.0f} "
            f"req/s, CPU a request: server {li['server_cpu_ms']:.2f} ms, load generator "
            f"{li['client_cpu_ms']:.2f} ms"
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
