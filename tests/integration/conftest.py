"""Shared by the integration tests: a real Zenoh router on a free loopback port, client
sessions on it, and small planned missions."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from planner.field import local_polygon
from planner.mission import Plan, plan_mission
from protocol.mission import Mission
from protocol.plan import CropSpec, SamplingSpec
from protocol.transport import ZenohEndpoints
from server.zenoh_session import open_session
from vehicle_agent.sim.harness import free_port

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


@pytest.fixture
def router() -> Iterator[str]:
    ep = f"tcp/127.0.0.1:{free_port()}"
    r = open_session(ZenohEndpoints(mode="router", listen=[ep]))
    yield ep
    r.close()


def client_session(ep: str) -> Any:
    return open_session(ZenohEndpoints(mode="client", connect=[ep]))
