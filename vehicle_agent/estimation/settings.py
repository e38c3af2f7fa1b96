"""The EKF's settings (`vehicle_agent.estimation.ekf`), and which estimator a vehicle runs.

Noise figures are the sensors' data-sheet values, never their unknown errors: the gyro's bias
and the odometry's scale are what the filter estimates. The simulator derives them from its
sensor model (`vehicle_agent.sim.sensors.SensorConfig.ekf_config`); the hardware platform
takes the defaults, which are the harsh profile's.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from vehicle_agent.estimation.common import GroundConfig

# "ekf": EkfEstimator, the default; "simple": SimpleEstimator (complementary filter), kept
# for comparison
EstimatorKind = Literal["ekf", "simple"]


class EkfConfig(GroundConfig):
    """Measurement noise, process noise, priors, the still phase and the latency buffer."""

    # measurements
    gps_sigma_m: float = Field(default=0.015, gt=0)  # per axis
    gps_vel_sigma_mps: float | None = Field(default=0.02, gt=0)  # None: velocity not fused
    compass_sigma_deg: float = Field(default=0.5, gt=0)
    gnss_heading_sigma_deg: float = Field(default=0.2, gt=0)  # dual-antenna heading
    gyro_noise_dps: float = Field(default=0.2, gt=0)  # per sample
    gyro_hz: float = Field(default=10.0, gt=0)
    tacho_scale_sigma: float = Field(default=0.005, ge=0)  # relative, per wheel and sample
    tacho_sigma_rad_s: float = Field(default=0.005, ge=0)  # additive, per wheel and sample
    radar_sigma_fraction: float = Field(default=0.025, gt=0)  # fused only while slipping
    # process
    accel_sigma_mps2: float = Field(default=2.0, gt=0)  # how fast the speed may change
    position_walk_m_sqrt_s: float = Field(default=0.0005, ge=0)  # unmodelled motion
    gyro_bias_walk_dps_sqrt_s: float = Field(default=0.002, ge=0)
    odometry_scale_walk_sqrt_s: float = Field(default=1e-5, ge=0)
    # priors
    initial_position_sigma_m: float = Field(default=0.5, gt=0)
    initial_heading_sigma_deg: float = Field(default=10.0, gt=0)
    gyro_bias_sigma_dps: float = Field(default=1.0, ge=0)  # until the still phase says better
    odometry_scale_sigma: float = Field(default=0.02, ge=0)
    # the still phase before a mission, and rest
    calibration_s: float = Field(default=5.0, ge=0)  # 0: no calibration
    still_rad_s: float = Field(default=0.01, gt=0)  # every wheel slower than this ...
    still_persist_s: float = Field(default=0.2, ge=0)  # ... for this long: at rest
    # latency and outliers
    history_s: float = Field(default=1.0, gt=0)  # fixes older than this are dropped
    gate_sigma: float = Field(default=6.0, gt=0)  # a fix this far off its prediction is refused
    gate_reset_count: int = Field(default=10, ge=1)  # ... unless that many in a row are

    @classmethod
    def ideal(cls) -> EkfConfig:
        """Exact sensors: the filter follows the measurements to well under a millimetre."""
        return cls(
            gps_sigma_m=1e-5,
            gps_vel_sigma_mps=None,
            compass_sigma_deg=1e-4,
            gnss_heading_sigma_deg=1e-4,
            gyro_noise_dps=1e-4,
            tacho_scale_sigma=0.0,
            tacho_sigma_rad_s=0.0,
            position_walk_m_sqrt_s=1e-4,
            gyro_bias_walk_dps_sqrt_s=0.0,
            odometry_scale_walk_sqrt_s=0.0,
            gyro_bias_sigma_dps=0.0,
            odometry_scale_sigma=0.0,
            calibration_s=0.0,
            gate_sigma=1e9,  # predictions are exact only to the integration's error
        )
