"""The simulated sensors' settings (`vehicle_agent.sim.sensors` describes them)."""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from vehicle_agent.estimation.settings import EkfConfig

DEG = math.pi / 180.0


class SensorConfig(BaseModel):
    """Sensor rates, noise and latency; `profile` selects ideal or realistic behaviour. A
    string is the profile alone. The ideal profile takes no noise figures."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    profile: Literal["ideal", "realistic"] = "realistic"
    gps_hz: float = Field(default=10.0, gt=0)
    gps_sigma_m: float = Field(default=0.015, ge=0)
    gps_latency_s: float = Field(default=0.1, ge=0, le=0.5)
    gps_vel_sigma: float = Field(default=0.02, ge=0)
    compass_hz: float = Field(default=20.0, gt=0)
    compass_sigma_deg: float = Field(default=0.5, ge=0)
    gyro_hz: float = Field(default=10.0, gt=0)
    gyro_noise_dps: float = Field(default=0.2, ge=0)
    gyro_bias_dps: float = Field(default=0.5, ge=0)
    gyro_bias_walk_dps_sqrt_s: float = Field(default=0.002, ge=0)
    odometry_scale: float = Field(default=1.01, gt=0.5, lt=1.5)
    encoder_resolution_deg: float = Field(default=0.0144, ge=0)
    tacho_scale_sigma: float = Field(default=0.005, ge=0)
    tacho_sigma_rad_s: float = Field(default=0.005, ge=0)
    radar_hz: float = Field(default=10.0, gt=0)
    tilt_hz: float = Field(default=20.0, gt=0)
    tilt_sigma_deg: float = Field(default=1.0, ge=0)
    dual_antenna_sigma_deg: float | None = Field(default=None, ge=0)  # None: one antenna
    gps_outages: list[tuple[float, float]] = Field(default_factory=list)
    wheel_slip: list[tuple[float, float, float]] = Field(default_factory=list)

    @model_validator(mode="before")
    @classmethod
    def _profile_alone(cls, data: Any) -> Any:
        return {"profile": data} if isinstance(data, str) else data

    @model_validator(mode="after")
    def _ideal_takes_no_figures(self) -> SensorConfig:
        figures = self.model_fields_set - {"profile", "gps_outages", "wheel_slip"}
        if self.ideal and figures:
            raise ValueError(f"the ideal profile takes no noise figures: {sorted(figures)}")
        return self

    @property
    def ideal(self) -> bool:
        return self.profile == "ideal"

    def ekf_config(self) -> EkfConfig:
        """The EKF's settings for these sensors: their noise figures as a data sheet gives
        them, never the bias or the scale they will have."""
        if self.ideal:
            return EkfConfig.ideal()
        return EkfConfig(
            gps_sigma_m=max(self.gps_sigma_m, 1e-4),
            gps_vel_sigma_mps=max(self.gps_vel_sigma, 1e-3),
            compass_sigma_deg=max(self.compass_sigma_deg, 1e-3),
            gnss_heading_sigma_deg=max(self.dual_antenna_sigma_deg or 0.0, 1e-3),
            gyro_noise_dps=max(self.gyro_noise_dps, 1e-4),
            gyro_hz=self.gyro_hz,
            gyro_bias_walk_dps_sqrt_s=self.gyro_bias_walk_dps_sqrt_s,
            tacho_scale_sigma=self.tacho_scale_sigma,
            tacho_sigma_rad_s=self.tacho_sigma_rad_s,
        )
