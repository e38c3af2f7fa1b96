"""The vehicle: model, control, estimation, the platforms it runs on (the simulator or the
machine), the link to the base station and the mission runner."""
