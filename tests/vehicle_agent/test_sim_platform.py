"""The simulator as a platform: legs fed one by one, as the base serves them."""

from __future__ import annotations

import math

import pytest

from planner.field import local_polygon
from planner.mission import Plan, plan_mission
from protocol.geometry import Pose2D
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


def _platform(plan: Plan) -> SimPlatform:
    return SimPlatform(
        plan.mission.legs[0],
        start=Pose2D(x=plan.start[0], y=plan.start[1], theta=0.0),
        world=world_for(plan.mission.legs, row_spacing=0.5, track=VehicleParams().track),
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
