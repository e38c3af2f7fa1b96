"""A platform with the core drive only (no joystick, no live tuning, no camera): the agent
refuses what needs a capability it has not got, with a reason, and drives the rest."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Literal

from planner.mission import Plan
from protocol.keys import VehicleKeys
from protocol.mission import MissionLeg
from server.bridge import Bridge
from tests.helpers.missions import FARM, small_plan
from transport import Handle, Link
from vehicle_agent.link.agent_link import AgentLink
from vehicle_agent.link.mission_client import MissionClient
from vehicle_agent.loop import RealtimePlatform
from vehicle_agent.platforms.base import (
    LiveTuning,
    ManualDriving,
    Platform,
    PlatformTelemetry,
    SampleCamera,
)
from vehicle_agent.platforms.sim import SimPlatform, world_for
from vehicle_agent.runner import MissionAgent
from vehicle_agent.sim.harness import start_pose


class DriveOnly:
    """The simulator through the core `Platform` protocol and nothing else."""

    def __init__(self, sim: SimPlatform) -> None:
        self._sim = sim

    @property
    def time(self) -> float:
        return self._sim.time

    @property
    def speed(self) -> float:
        return self._sim.speed

    @property
    def tick_late_s(self) -> float:
        return self._sim.tick_late_s

    @property
    def faults(self) -> list[str]:
        return self._sim.faults

    def drive_leg(self, leg: MissionLeg, *, budget_s: float) -> float | None:
        return self._sim.drive_leg(leg, budget_s=budget_s)

    def tick(self) -> None:
        self._sim.tick()

    def interrupt(self) -> None:
        self._sim.interrupt()

    def stop(self, how: Literal["brake", "off"] = "brake") -> None:
        self._sim.stop(how)

    def release(self) -> None:
        self._sim.release()

    def telemetry(self) -> PlatformTelemetry:
        return self._sim.telemetry()

    def on_tick(self, fn: Callable[[float], None]) -> Handle:
        return self._sim.on_tick(fn)


def _sim() -> tuple[SimPlatform, Plan]:
    plan = small_plan(12)
    sim = SimPlatform(
        plan.mission.legs[0],
        start=start_pose(plan),
        world=world_for(plan.mission.legs, row_spacing=1.0, track=1.0),
    )
    return sim, plan


def test_the_simulator_and_the_real_time_loop_have_every_capability() -> None:
    sim, _ = _sim()
    rt = RealtimePlatform(sim, hz=50.0)
    for p in (sim, rt):
        assert isinstance(p, ManualDriving) and isinstance(p, LiveTuning)
        assert isinstance(p, SampleCamera)
    rt.close()
    core: Platform = DriveOnly(sim)
    assert not isinstance(core, ManualDriving | LiveTuning | SampleCamera)


def test_without_the_capabilities_manual_tuning_and_photos_are_refused(
    loopback_links: Callable[[], Link], tmp_path: Path
) -> None:
    sim, plan = _sim()
    s = loopback_links()
    bridge = Bridge(loopback_links(), FARM, tmp_path / "base")
    mission = plan.mission
    bridge.assign("av01", mission)
    link = AgentLink(s, VehicleKeys(FARM, "av01"), clock=lambda: sim.time)
    client = MissionClient.open(mission.mission_id, tmp_path / "av01.json")
    agent = MissionAgent(link, client, DriveOnly(sim), geofence=mission.geofence)
    sent: dict[str, bool] = {}

    def operator(t: float) -> None:
        if t >= 2.0 and "manual" not in sent:
            sent["manual"] = True
            bridge.command("av01", "manual")
            bridge.tune("av01", {"v_ref": 0.6})
            deadline = time.perf_counter() + 2.0
            while not (link.commands and link.param_updates) and time.perf_counter() < deadline:
                time.sleep(0.0005)
        camera_errors = [e for e in agent.events if e.kind == "camera_error"]
        if camera_errors and "abort" not in sent:
            sent["abort"] = True
            agent.local_command("abort")

    sim.on_tick(operator)
    try:
        assert agent.run() is False and agent.mode == "aborted"
        details = {e.kind: e.detail for e in reversed(agent.events)}
        assert details["command"].startswith("manual (refused): this vehicle cannot be driven")
        assert details["params_refused"] == (
            "base #1: this vehicle cannot be tuned while it drives"
        )
        assert "this vehicle has no sample camera" in details["camera_error"]
        assert not any(e.kind == "params" for e in agent.events)
        # the legs before the first sample were driven as planned
        first_sample = min(w.seq for w in mission.waypoints if w.kind == "sample")
        p = bridge.progress("av01")
        assert p is not None and p.done == first_sample - 1
    finally:
        link.close()
        bridge.close()
