"""`agbot agent --platform hardware` as a process, against `agbot fake-vehicle` as another:
CAN frames between them on python-can's udp_multicast bus, NMEA over TCP (pyserial's
socket://), photos from the fake's HTTP camera, legs and photos through a base bridge on a
real router. Everything in real time."""

from __future__ import annotations

import csv
import json
import random
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from planner.field import local_polygon
from planner.mission import plan_mission
from protocol.messages import image_kind
from protocol.plan import CropSpec, SamplingSpec
from protocol.potentials import LinePotential
from protocol.vehicle import VehicleParams
from server.bridge import Bridge
from tests.helpers.missions import FARM
from transport import Link
from vehicle_agent.sim.analysis import wheel_lane_offsets

AGBOT = str(Path(sys.executable).with_name("agbot"))


def _events(bridge: Bridge) -> str:
    """The agent's events as the base got them, a line each."""
    return "\n".join(f"{e.t:.2f} {e.kind} {e.detail}" for e in bridge.events["av01"])


@pytest.mark.slow
def test_the_hardware_agent_drives_the_fake_vehicle_across_processes(
    router: str, zenoh_links: Callable[[], Link], tmp_path: Path
) -> None:
    # two 10 m lanes with three samples each: about a minute of driving
    plan = plan_mission(
        local_polygon([(0, 0), (6, 0), (6, 14), (0, 14)]),
        CropSpec(row_spacing=1.0, sowing_direction_deg=0.0, headland_m=2.0),
        sampling=SamplingSpec(spacing_m=4.0, every_lanes=1),
    )
    m = plan.mission
    mission_file = tmp_path / "mission.json"
    mission_file.write_text(m.model_dump_json())
    group = f"239.74.{random.randint(1, 254)}.{random.randint(1, 254)}"
    trace = tmp_path / "trace.csv"
    bridge = Bridge(zenoh_links(), FARM, tmp_path / "base")
    fake = subprocess.Popen(
        [AGBOT, "fake-vehicle", str(mission_file), "--can-channel", group,
         "--row-spacing", "1.0", "--trace", str(trace)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    agent = None
    try:
        assert fake.stdout is not None
        urls = json.loads(fake.stdout.readline())
        bridge.assign("av01", m)
        agent = subprocess.Popen(
            [AGBOT, "agent", "--platform", "hardware", "--connect", router, "--farm", FARM,
             "--vehicle", "av01", "--data-dir", str(tmp_path / "agent"),
             "--mission", str(mission_file), "--can-interface", "udp_multicast",
             "--can-channel", group, "--nmea-port", urls["nmea"], "--camera-url", urls["camera"]],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        try:
            out, _ = agent.communicate(timeout=300)
        except subprocess.TimeoutExpired:
            agent.kill()
            out, _ = agent.communicate()
            pytest.fail(f"the agent did not finish in 300 s:\n{out}\n{_events(bridge)}")
        print(out, _events(bridge), sep="\n")  # what it lived through (pytest -rP shows it)
        assert agent.returncode == 0, out
        p = bridge.progress("av01")
        assert p is not None and p.finished
        assert sorted(p.records) == list(range(len(m.legs)))
        assert all(r.served == 1 for r in p.records.values())
        metas = {f.stem: json.loads(f.read_text()) for f in bridge.photos.root.glob("*/*.json")}
        assert {meta["sample_id"] for meta in metas.values()} == {
            w.id for w in m.waypoints if w.kind == "sample"
        }
        for sha in metas:
            assert image_kind(bridge.photos.path(sha).read_bytes()) == "png"
    finally:
        if agent is not None and agent.poll() is None:
            agent.kill()
        fake.send_signal(signal.SIGTERM)
        fake.wait(20)
        bridge.close()
    # the truth, as the fake vehicle lived it: wheels in their inter-row lanes
    with trace.open() as f:
        rows = np.array([[float(v) for v in r] for r in list(csv.reader(f))[1:]])
    tel = np.c_[rows[:, 0], rows[:, 1:4]]
    worst, seen = 0.0, 0
    for leg in m.legs:
        pot = leg.potential
        if leg.kind != "lane" or not isinstance(pot, LinePotential):
            continue
        h = pot.heading
        along = np.cos(h) * (tel[:, 1] - pot.origin.x) + np.sin(h) * (tel[:, 2] - pot.origin.y)
        across = -np.sin(h) * (tel[:, 1] - pot.origin.x) + np.cos(h) * (tel[:, 2] - pot.origin.y)
        # away from the ends, where the vehicle crabs over to the next lane
        on = (along > 0.25) & (along < pot.length - 0.25) & (np.abs(across) < 0.5)
        seen += int(on.sum())
        if on.any():
            off = wheel_lane_offsets(tel[on], pot, VehicleParams())
            worst = max(worst, float(np.abs(off).max()))
    assert seen > 150  # about 17 m of lanes at 20 Hz
    assert worst < 0.05
