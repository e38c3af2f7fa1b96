"""The vehicle behind one interface: the simulator (`sim`) or the machine (`hardware`)."""

from vehicle_agent.platforms.base import Photo, Platform
from vehicle_agent.platforms.sim import SimPlatform

__all__ = ["Photo", "Platform", "SimPlatform"]
