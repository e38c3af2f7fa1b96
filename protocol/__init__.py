"""Wire contract shared by the base station and the vehicle agent.

Data only: pydantic models and constants, importing nothing else of ours.
"""

from protocol.control import ControllerSettings
from protocol.geometry import Point2D, Pose2D, wrap_angle
from protocol.potentials import (
    ArcPotential,
    LinePotential,
    PointPotential,
    Potential,
    SumPotential,
    potential_adapter,
)
from protocol.vehicle import VehicleParams, WheelMount

SCHEMA_VERSION = 1

__all__ = [
    "SCHEMA_VERSION",
    "ArcPotential",
    "ControllerSettings",
    "LinePotential",
    "Point2D",
    "PointPotential",
    "Pose2D",
    "Potential",
    "SumPotential",
    "VehicleParams",
    "WheelMount",
    "potential_adapter",
    "wrap_angle",
]
