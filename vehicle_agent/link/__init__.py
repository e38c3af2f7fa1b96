"""The vehicle's link to the base station (the mission exchange; Zenoh transport to come)."""
