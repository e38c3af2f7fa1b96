"""`agbot server` with a large plan in flight: the plan is stopped when its client goes away
(its worker slot frees at once), and SIGTERM stops the server within 5 s, its workers with it."""

from __future__ import annotations

import http.client
import json
import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

from tests.helpers.api import rectangle
from tests.helpers.procs import alive, descendants
from tests.helpers.waiting import until
from vehicle_agent.sim.harness import free_port

from .test_server_restart import AGBOT, TOKEN, Api

# 3 km x 3 km (900 ha): a plan of many seconds, under every count limit (samples sparse
# enough: 20 m apart on every 4th lane, the default, would be over 100,000 and refused at once)
BIG = rectangle(75.0, 50.0)
JOB = {"row_spacing": 0.5, "sowing_direction_deg": 0.0, "headland_m": 6.0, "mode": "coverage",
       "sampling": {"spacing_m": 500.0, "every_lanes": 50}}  # fmt: skip


def _server(data: Path, port: int) -> subprocess.Popen[str]:
    env = {**os.environ, "AGBOT_ADMIN_TOKEN": TOKEN, "AGBOT_PLAN_WORKERS": "1",
           "AGBOT_PLAN_QUEUE": "0", "AGBOT_PLAN_BUDGET_S": "120"}  # fmt: skip
    return subprocess.Popen(
        [AGBOT, "server", "--data-dir", str(data), "--port", str(port),
         "--zenoh-listen", f"tcp/127.0.0.1:{free_port()}"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _start_plan(port: int, fid: str) -> socket.socket:
    """A preview of the big field sent on a raw socket (closed by the caller to leave)."""
    body = json.dumps({**JOB, "field_id": fid}).encode()
    sock = socket.create_connection(("127.0.0.1", port))
    sock.sendall(
        b"POST /api/v1/jobs/preview HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
        + f"Authorization: Bearer {TOKEN}\r\nContent-Length: {len(body)}\r\n\r\n".encode()
        + body
    )
    return sock


def _preview_status(port: int, fid: str) -> int:
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    small = {**JOB, "field_id": fid}
    c.request("POST", "/api/v1/jobs/preview", json.dumps(small),
              {"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"})  # fmt: skip
    return c.getresponse().status


@pytest.mark.slow
def test_a_plan_stops_when_its_client_leaves_and_sigterm_stops_the_server(
    tmp_path: Path,
) -> None:
    port = free_port()
    server = _server(tmp_path / "server", port)
    api = Api(port)
    try:
        assert api.up(), server.stderr.read() if server.stderr else ""
        big = api.call("POST", "/fields", {"name": "big", "boundary": BIG})["id"]
        small = api.call("POST", "/fields", {"name": "small", "boundary": rectangle()})["id"]
        assert _preview_status(port, small) == 200  # the forkserver warm

        # the client leaves mid-plan: the worker is killed and its slot free again
        before = descendants(server.pid)
        sock = _start_plan(port, big)
        assert until(lambda: len(descendants(server.pid) - before) > 0, 20.0)
        worker = descendants(server.pid) - before
        sock.settimeout(0.5)
        with pytest.raises(TimeoutError):  # no answer yet: the big plan is being made
            sock.recv(1)
        assert _preview_status(port, small) == 503  # the one slot is taken
        sock.close()
        assert until(lambda: not any(alive(p) for p in worker), 5.0), "the plan ran on"
        assert until(lambda: _preview_status(port, small) == 200, 5.0)

        # SIGTERM with a plan in flight: down within 5 s, the plan's worker with it
        sock = _start_plan(port, big)
        before_term = descendants(server.pid)
        assert until(lambda: len(descendants(server.pid) - before_term) > 0, 20.0)
        everything = descendants(server.pid)
        t0 = time.monotonic()
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=10)
        took = time.monotonic() - t0
        sock.close()
        assert took <= 5.0, f"SIGTERM took {took:.1f} s"
        assert until(lambda: not any(alive(p) for p in everything), 5.0)
    finally:
        if server.poll() is None:
            server.kill()
            server.wait()
