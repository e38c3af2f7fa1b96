"""The vehicle: model, controller, simulator, estimation and (later) runtime and links."""
