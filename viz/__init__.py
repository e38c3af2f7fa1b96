"""The live 3D view (viser). Imports only `protocol` and viser, so the base station can show
the same scene from the telemetry it receives."""

from viz._live import LiveView
from viz._scene import (
    ControlsHandle,
    FieldView,
    MissionHandle,
    PlotsHandle,
    VehicleHandle,
    lane_error,
)

__all__ = [
    "ControlsHandle",
    "FieldView",
    "LiveView",
    "MissionHandle",
    "PlotsHandle",
    "VehicleHandle",
    "lane_error",
]
