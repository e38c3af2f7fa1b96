"""What both estimators share: the settings of the tilt low-pass and the wheel-slip detector
(thesis section 2.1.4), which `vehicle_agent.estimation.ground` runs.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class GroundConfig(BaseModel):
    """The tilt filter's and the slip detector's settings."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    tilt_tau_s: float = Field(default=1.0, gt=0)
    slip_fraction: float = Field(default=0.15, gt=0)
    slip_min_mps: float = Field(default=0.1, gt=0)
    slip_persist_s: float = Field(default=0.5, ge=0)
