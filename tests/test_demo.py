"""`agbot demo`: the base station and a simulated vehicle as two processes over Zenoh, one job
from the farmer's API calls to the weed map in its three formats."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from tests.helpers.procs import alive, descendants
from tests.helpers.waiting import until
from vehicle_agent.sim.harness import free_port

AGBOT = str(Path(sys.executable).with_name("agbot"))


@pytest.mark.slow
def test_the_demo_runs_the_whole_system_to_a_weed_map(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    r = subprocess.run(
        [AGBOT, "demo", "--out", str(out), "--exit-when-done", "--speed", "20",
         "--port", str(free_port()), "--viz-port", str(free_port())],
        check=False, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr + (out / "vehicle.log").read_text()
    lines = r.stdout.splitlines()
    assert lines[0].startswith("agbot demo: base station http://127.0.0.1:")
    password = (out / "demo_password").read_text().strip()
    assert f"log in as 'demo' with password '{password}'" in r.stdout
    assert any("3D view http://127.0.0.1:" in line for line in lines)
    assert lines[-1].startswith("  done: 36 photos analysed")
    fc = json.loads((out / "weedmap.geojson").read_text())
    assert fc["properties"]["samples"] == 36 and len(fc["features"]) > 100
    from rasterio.io import MemoryFile

    with MemoryFile((out / "weedmap.tif").read_bytes()) as mem, mem.open() as ds:
        assert ds.crs is not None and ds.width > 5 and ds.height > 5
    with zipfile.ZipFile(out / "weedmap.isoxml.zip") as z:
        assert any(n.upper().endswith("TASKDATA.XML") for n in z.namelist())
    assert (out / "weedmap.png").stat().st_size > 10_000
    # the vehicle drove every leg once, on its real-time loop
    loop = json.loads((out / "vehicle" / "loop.json").read_text())
    assert loop["completed"] and loop["photos"] == 36


@pytest.mark.slow
def test_sigterm_stops_the_demo_and_everything_it_started(tmp_path: Path) -> None:
    demo = subprocess.Popen(
        [AGBOT, "demo", "--out", str(tmp_path / "demo"), "--speed", "20",
         "--port", str(free_port()), "--viz-port", str(free_port())],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        assert demo.stdout is not None
        for line in demo.stdout:  # up to the vehicle started: the server and the agent run
            if "simulated vehicle" in line:
                break
        started = descendants(demo.pid)
        assert len(started) >= 2, started
        demo.send_signal(signal.SIGTERM)
        assert demo.wait(timeout=30) == 0
        assert until(lambda: not any(alive(p) for p in started), 15.0), "children left running"
    finally:
        if demo.poll() is None:
            demo.kill()
            demo.wait()
