"""Which estimator a vehicle runs: the EKF (the default) or the complementary filter."""

from __future__ import annotations

from typing import Protocol

from protocol.vehicle import VehicleParams
from vehicle_agent import accel
from vehicle_agent.estimation.readings import Readings
from vehicle_agent.estimation.settings import EkfConfig, EstimatorKind
from vehicle_agent.estimation.simple import Estimate, EstimatorConfig, SimpleEstimator


class Estimator(Protocol):
    def update(self, r: Readings) -> Estimate: ...


def make_estimator(
    kind: EstimatorKind,
    params: VehicleParams,
    *,
    x: float,
    y: float,
    theta: float,
    ekf: EkfConfig | None = None,
    simple: EstimatorConfig | None = None,
    accelerated: bool = True,
) -> Estimator:
    """An estimator starting at (x, y, theta); `accelerated`: the compiled EKF (or, for the
    simple one, kinematics) when built and fresh (`vehicle_agent.accel`)."""
    if kind == "simple":
        cfg = simple or EstimatorConfig()
        return SimpleEstimator(params, cfg, x=x, y=y, theta=theta, accelerated=accelerated)
    mod = accel.load("ekf", accelerated=accelerated)
    est: Estimator = mod.EkfEstimator(params, ekf or EkfConfig(), x=x, y=y, theta=theta)
    return est
