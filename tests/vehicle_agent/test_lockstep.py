"""The simulated vehicle in lockstep with its controller: a busy machine (here, ticks that
stall the loop's thread far past the loop-stall limit) slows the run in wall time but changes
nothing in simulated time, and the watchdog does not see it; on hardware it does."""

from __future__ import annotations

import time
import uuid

import can
import numpy as np
import serial

from geo import Projector
from planner.field import local_polygon
from planner.mission import Plan, plan_mission
from protocol.geometry import Pose2D
from protocol.plan import CropSpec, SamplingSpec
from protocol.vehicle import VehicleParams
from vehicle_agent.loop import RealtimePlatform
from vehicle_agent.platforms.hardware import CanPlatform
from vehicle_agent.platforms.nmea import NmeaReader
from vehicle_agent.platforms.sim import SimPlatform, world_for
from vehicle_agent.safety import SafetyConfig, Supervisor

STALL_S = 0.3  # each stall: well past the loop-stall limit
assert SafetyConfig().loop_stall_s < STALL_S


def _plan() -> Plan:
    return plan_mission(
        local_polygon([(0, 0), (10, 0), (10, 14), (0, 14)]),
        CropSpec(row_spacing=0.5, sowing_direction_deg=90.0, headland_m=4.0),
        sampling=SamplingSpec(spacing_m=4.0, every_lanes=2),
    )


def _sim(plan: Plan) -> SimPlatform:
    legs = plan.mission.legs
    return SimPlatform(
        legs[0],
        start=Pose2D(x=plan.start[0], y=plan.start[1], theta=0.0),
        world=world_for(legs, row_spacing=0.5, track=VehicleParams().track),
    )


def test_a_stalling_machine_changes_nothing_in_simulated_time() -> None:
    plan = _plan()
    leg = plan.mission.legs[0]
    alone = _sim(plan)
    end = alone.drive_leg(leg, budget_s=120.0)
    assert end is not None

    paced = _sim(plan)
    late: list[tuple[float, float]] = []  # (wall-clock lateness, what the watchdog sees)

    def busy(t: float) -> None:  # a busy machine: every 50th tick the thread loses 0.3 s
        if round(t / paced.sim.dt) % 50 == 0:
            time.sleep(STALL_S)
        late.append((rt.loop.last_late_s, rt.tick_late_s))

    paced.on_tick(busy)
    rt = RealtimePlatform(paced, hz=50.0, speed=20.0)
    paced.begin_leg(leg)  # handed over before the first tick, as `alone`'s
    rt.start()
    try:
        got = rt.drive_leg(leg, budget_s=120.0)
    finally:
        rt.close()
    wall, seen = np.array(late).T
    assert (wall > 0.9 * STALL_S).sum() >= 5  # the loop did stall, many times
    assert rt.loop.stats.overruns >= 5
    assert seen.max() == 0.0  # and the watchdog never saw it: the plant waited for its ticks
    # the leg ended on the same tick, through the same states: no simulated time skipped
    assert got == end
    n = len(alone.sim.tel)
    assert np.array_equal(np.array(paced.sim.tel[:n]), np.array(alone.sim.tel))


def test_on_hardware_a_stalled_tick_is_late_for_the_watchdog() -> None:
    """The real plant does not wait: the same stall on the CAN platform's loop is a stall."""
    leg = _plan().mission.legs[0]
    bus = can.Bus(channel=f"agbot-{uuid.uuid4().hex[:8]}", interface="virtual")
    port = serial.serial_for_url("loop://", timeout=0)
    hw = CanPlatform(leg, bus=bus, nmea=NmeaReader(port, Projector.for_point(5.0, 52.0)),
                     start=Pose2D(x=0.0, y=0.0, theta=0.0))  # fmt: skip
    rt = RealtimePlatform(hw, hz=50.0)
    sup = Supervisor(SafetyConfig(loop_stall_s=0.2))
    stalled: list[float] = []

    def tick(t: float) -> None:
        sup.update(t, link_age_s=0.0, gps_ok=True, position_sigma=0.0, tick_late_s=rt.tick_late_s)
        if not stalled:
            stalled.append(t)
            time.sleep(STALL_S)

    hw.on_tick(tick)
    rt.start()
    try:
        deadline = time.monotonic() + 10.0
        while "loop_stall" not in sup.reasons and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        rt.close()
        bus.shutdown()
    assert "loop_stall" in sup.reasons and sup.mode() == "stopped"
    ok, why = sup.command("resume")  # cleared by the operator's resume alone
    assert ok and why is None and sup.halt is None
