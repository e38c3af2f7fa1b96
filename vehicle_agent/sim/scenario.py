"""The closed-loop scenario file of `agbot sim` (JSON).

Keys: duration_s, control_hz, seed, sensors ("ideal" | "realistic", or the sensor model's
figures: `vehicle_agent.sim.sensors.SensorConfig`), estimator ("ekf" | "simple"),
static_friction, start {x, y, theta}, disturbances {slope_deg, downhill_heading, drag_n,
drag_start_s, gps_outages}, legs. A leg is flat JSON: its `type` ("point" | "line" | "arc"),
its geometry, optional potential gains (kp, kc, kth, ka, ...), optional controller gains (kd,
ki, kd_min, kd_max, v_ref, td, integral_p1_bound, friction_compensation) and, for points, a
`tolerance`. Omitted gains take the project's tuned defaults
(`vehicle_agent.control.legs.LEG_DEFAULTS`).
"""

from __future__ import annotations

import json
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, model_validator

from protocol.geometry import Pose2D
from vehicle_agent.control.legs import DriveLeg
from vehicle_agent.estimation.settings import EstimatorKind
from vehicle_agent.sim.sensors import SensorConfig


class Disturbances(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    slope_deg: float = Field(default=0.0, ge=0.0, lt=45.0)
    downhill_heading: float = 0.0
    drag_n: float = Field(default=0.0, ge=0.0)
    drag_start_s: float = Field(default=0.0, ge=0.0)
    gps_outages: list[tuple[float, float]] = Field(default_factory=list)
    # [t0, t1, excess]: the wheels turn by `excess` (0.2: 20 %) more than the ground passes
    wheel_slip: list[tuple[float, float, float]] = Field(default_factory=list)

    @model_validator(mode="after")
    def _outages(self) -> Disturbances:
        for a, b in self.gps_outages:
            if b <= a:
                raise ValueError(f"gps_outages: window [{a}, {b}] must end after it starts")
        for a, b, excess in self.wheel_slip:
            if b <= a:
                raise ValueError(f"wheel_slip: window [{a}, {b}] must end after it starts")
            if not 0.0 <= excess <= 5.0:
                raise ValueError(f"wheel_slip: excess {excess} must be within [0, 5]")
        return self


class Scenario(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    duration_s: float = Field(gt=0.0, le=24 * 3600)
    control_hz: float = Field(default=50.0, gt=0.0, le=2000.0)
    # RK4 steps of the plant per control tick (the inputs are held over the tick either way)
    plant_substeps: int = Field(default=1, ge=1, le=1000)
    seed: int = 0
    sensors: SensorConfig = SensorConfig()
    # the EKF, or the complementary filter it replaced (for comparison)
    estimator: EstimatorKind = "ekf"
    static_friction: bool = True
    start: Pose2D = Pose2D(x=0.0, y=0.0, theta=0.0)
    disturbances: Disturbances = Disturbances()
    legs: list[DriveLeg] = Field(min_length=1)
    description: str | None = None
    # Steer before driving: a leg that begins at rest first turns the wheel pair to within
    # this angle [rad] of its references with the propulsion off (None: drive at once, as the
    # thesis's simulations do).
    align_steering_rad: float | None = Field(default=None, gt=0.0, le=1.0)
    align_timeout_s: float = Field(default=10.0, gt=0.0)

    @classmethod
    def load(cls, path: str | Path) -> Scenario:
        return cls.model_validate(json.loads(Path(path).read_text(encoding="utf-8")))


__all__ = ["Disturbances", "Scenario"]
