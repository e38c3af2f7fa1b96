"""State estimation from the vehicle's sensors."""

from vehicle_agent.estimation.simple import Estimate, EstimatorConfig, SimpleEstimator

__all__ = ["Estimate", "EstimatorConfig", "SimpleEstimator"]
