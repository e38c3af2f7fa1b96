"""The link of a simulation that runs slower than real time (a busy machine): its heartbeats
come further apart in wall time, which is no lost link (`MissionAgent._link_age`)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from protocol.keys import VehicleKeys
from server.bridge import Bridge
from tests.helpers.missions import FARM, small_plan
from transport import Link
from vehicle_agent.link.agent_link import AgentLink
from vehicle_agent.link.mission_client import MissionClient
from vehicle_agent.platforms.sim import SimPlatform, world_for
from vehicle_agent.runner import MissionAgent
from vehicle_agent.safety import SafetyConfig
from vehicle_agent.sim.harness import start_pose


def test_a_simulation_at_a_third_of_real_time_keeps_its_link(
    loopback_links: Callable[[], Link], tmp_path: Path
) -> None:
    plan = small_plan(12)
    bridge = Bridge(loopback_links(), FARM, tmp_path / "base")
    bridge.assign("av01", plan.mission)
    platform = SimPlatform(
        plan.mission.legs[0],
        start=start_pose(plan),
        world=world_for(plan.mission.legs, row_spacing=1.0, track=1.0),
    )
    # the link's (wall) clock runs three times the simulated one: heartbeats, due every
    # simulated second, come 3 s apart on it, past the 2 s link timeout
    slow = 3.0
    link = AgentLink(
        loopback_links(), VehicleKeys(FARM, "av01"), clock=lambda: slow * platform.time
    )
    safety = SafetyConfig(auto_resume_on_link=True)  # a lost link would clear itself, logged
    assert slow * 1.0 > safety.link_timeout_s
    client = MissionClient.open(plan.mission.mission_id, tmp_path / "av01.json")
    agent = MissionAgent(link, client, platform, safety=safety, geofence=plan.mission.geofence)
    try:
        assert agent.run()
    finally:
        link.close()
    assert [e.detail for e in agent.events if e.kind == "stop"] == []
    p = bridge.progress("av01")
    assert p is not None and p.finished
