"""The simulator: plant integration, steering motors, sensors, disturbances, scenarios."""
