"""State estimation from the vehicle's sensors."""

from vehicle_agent.estimation.ekf import EkfEstimator
from vehicle_agent.estimation.settings import EkfConfig, EstimatorKind
from vehicle_agent.estimation.simple import Estimate, EstimatorConfig, SimpleEstimator

__all__ = [
    "EkfConfig",
    "EkfEstimator",
    "Estimate",
    "EstimatorConfig",
    "EstimatorKind",
    "SimpleEstimator",
]
