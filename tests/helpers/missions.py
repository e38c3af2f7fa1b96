"""Small planned missions, for the integration tests and others."""

from __future__ import annotations

from planner.field import local_polygon
from planner.mission import Plan, plan_mission
from protocol.mission import Mission
from protocol.plan import CropSpec, SamplingSpec

FARM = "test-farm"


def small_plan(width: float) -> Plan:
    """A `width` x 20 m field, rows every metre north-south, a sample every 8 m of every
    third lane."""
    return plan_mission(
        local_polygon([(0, 0), (width, 0), (width, 20), (0, 20)]),
        CropSpec(row_spacing=1.0, sowing_direction_deg=90.0, headland_m=4.0),
        sampling=SamplingSpec(spacing_m=8.0, every_lanes=3),
    )


def mission(width: float) -> Mission:
    return small_plan(width).mission
