"""The simulator as a platform: legs fed one by one, as the base serves them."""

from __future__ import annotations

import math

import pytest

from planner.field import local_polygon
from planner.mission import Plan, plan_mission
from protocol.geometry import Pose2D
from protocol.mission import MissionLeg
from protocol.plan import CropSpec, SamplingSpec
from protocol.vehicle import VehicleParams
from vehicle_agent.platforms.sim import SimPlatform, world_for


def _plan() -> Plan:
    return plan_mission(
        local_polygon([(0, 0), (14, 0), (14, 16), (0, 16)]),
        CropSpec(row_spacing=0.5, sowing_direction_deg=90.0, headland_m=4.0),
        sampling=SamplingSpec(spacing_m=4.0, every_lanes=2),
    )


def test_the_synthetic_rows_are_where_the_planner_put_them() -> None:
    plan = _plan()
    w = world_for(plan.mission.legs, row_spacing=0.5, track=VehicleParams().track)
    # the same direction: the lane's heading is atan2's, the planner's frame is not wrapped
    assert math.remainder(w.heading - plan.layout.frame.heading, math.tau) == pytest.approx(
        0.0, abs=1e-9
    )
    assert w.row_spacing == 0.5
    for off in plan.layout.row_offsets:
        k = (off - w.row_offsets[0]) / 0.5
        assert abs(k - round(k)) < 1e-6


def test_legs_fed_one_by_one_all_complete_and_photos_are_taken_at_rest() -> None:
    plan = _plan()
    legs = plan.mission.legs
    p = SimPlatform(
        legs[0],
        start=Pose2D(x=plan.start[0], y=plan.start[1], theta=plan.layout.frame.heading),
        world=world_for(legs, row_spacing=0.5, track=VehicleParams().track),
    )
    done = []
    for leg in legs:
        t = p.drive_leg(leg, budget_s=300.0)
        assert t is not None, f"leg {leg.seq} not completed"
        assert p.drive_leg(leg, budget_s=300.0) == t  # asked again: already done
        done.append(t)
        for action in leg.actions:
            wp = next(w for w in plan.mission.waypoints if w.id == action.sample_id)
            photo = p.photograph()
            assert math.hypot(photo.x - wp.x, photo.y - wp.y) < 0.15
            assert p.sim.est.speed < 0.1
            assert photo.image.startswith(b"\x89PNG")
    assert done == sorted(done)
    assert len(p.sim.records) == len(legs)


def _platform(
    plan: Plan,
    legs: list[MissionLeg] | None = None,
    *,
    theta: float = 0.0,
    accelerated: bool = True,
) -> SimPlatform:
    """A simulated vehicle at the plan's start facing `theta`, on the rows of `legs` (default
    the mission's)."""
    legs = plan.mission.legs if legs is None else legs
    return SimPlatform(
        legs[0],
        start=Pose2D(x=plan.start[0], y=plan.start[1], theta=theta),
        world=world_for(legs, row_spacing=0.5, track=VehicleParams().track),
        accelerated=accelerated,
    )


def test_a_leg_cannot_be_skipped_while_one_is_unfinished() -> None:
    plan = _plan()
    legs = plan.mission.legs
    p = _platform(plan)
    assert p.drive_leg(legs[0], budget_s=0.1) is None  # out of time: unfinished
    with pytest.raises(ValueError, match="unfinished"):
        p.drive_leg(legs[1], budget_s=1.0)
    assert p.drive_leg(legs[0], budget_s=300.0) is not None  # goes on where it was


def test_a_resumed_mission_starts_on_the_leg_the_base_serves() -> None:
    """Built for leg 0, the simulator starts on whichever leg comes first (after an agent
    restart the base's record decides); once a leg is completed, none may be skipped."""
    plan = _plan()
    legs = plan.mission.legs
    p = _platform(plan)
    assert p.drive_leg(legs[1], budget_s=300.0) is not None
    assert len(p.sim.records) == 1 and p.sim.seq.leg.potential == legs[1].potential
    with pytest.raises(ValueError, match="legs have been driven"):
        p.sim.restart_with(p.sim.legs[0], p.time)


@pytest.mark.parametrize("accelerated", [True, False])
def test_ticking_a_leg_to_its_end_is_the_same_with_a_tick_listener_or_without(
    accelerated: bool,
) -> None:
    """`drive_ticks` runs its loop inside the simulator unless a listener wants every tick;
    both loops end each leg on the same tick with the same energy, and say why they ended:
    the leg done, its time budget spent, or the vehicle standing still."""
    plan = _plan()
    legs = plan.mission.legs[:4]
    runs = []
    for listen in (False, True):
        p = _platform(plan, legs, theta=plan.layout.frame.heading, accelerated=accelerated)
        ticks: list[float] = []
        if listen:
            p.on_tick(ticks.append)
        out = []
        for leg in legs:
            p.begin_leg(leg)
            why = p.drive_ticks(budget_s=300.0, still_speed=0.01, still_s=20.0)
            out.append((why, p.leg_end(), p.time, p.energy_j))
        p.begin_leg(legs[-1])  # done: no tick
        assert p.drive_ticks(budget_s=300.0, still_speed=0.01, still_s=20.0) == "ended"
        assert not listen or len(ticks) == round(p.time / p.sim.dt)
        runs.append(out)
    assert runs[0] == runs[1]
    assert [r[0] for r in runs[0]] == ["ended"] * len(legs)
    assert all(r[3] > 0.0 for r in runs[0])
    # a budget too short for the next leg; then a vehicle stopped by its brakes stands
    for listen in (False, True):
        p = _platform(plan, legs, theta=plan.layout.frame.heading, accelerated=accelerated)
        if listen:
            p.on_tick(lambda t: None)
        p.begin_leg(legs[0])
        assert p.drive_ticks(budget_s=1.0, still_speed=0.01, still_s=20.0) == "timed out"
        assert p.time == pytest.approx(1.0, abs=p.sim.dt)
        p.stop("brake")
        t0 = p.time
        assert p.drive_ticks(budget_s=300.0, still_speed=0.01, still_s=5.0) == "stood"
        assert 5.0 <= p.time - t0 < 10.0
