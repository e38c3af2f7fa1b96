"""Simulated sensors as on the thesis's vehicle (chapter 2, tables 2.2-2.7), harsh by default.

`ideal`: every quantity exact at every control tick, no latency, no bias.
`realistic` (the defaults below): a MEMS IMU and an RTK receiver as on today's field robots,
harsher than the thesis's fibre-optic gyro: RTK GPS at 10 Hz, 15 mm per axis, 100 ms latency,
velocity 2 cm/s; compass 0.5 deg at 20 Hz; gyro at 10 Hz with 0.2 deg/s noise and a turn-on
bias of 0.5 deg/s (its sign drawn from the seed) drifting as a random walk; tachometers
reading 1 % fast (the odometry's scale: a tyre's rolling radius is never the nominal one),
with 0.5 % scale noise and up to 0.005 rad/s noise (none at rest); steering encoders quantised
to 0.0144 deg; ground-speed radar at 10 Hz with 5 % (below 0.9 m/s) or 3 % error; tilt sensor
at 20 Hz with 1 deg noise (the table's +-4 deg is an accuracy bound) reading pitch and roll on
the field's slope as the vehicle's heading meets it; optionally a dual-antenna GNSS heading
with the fix (`dual_antenna_sigma_deg`). Every figure is a key of `SensorConfig`, so a
scenario can set any of them (`"sensors": {"profile": "realistic", "gps_latency_s": 0.05}`);
`"sensors": "realistic"` means the defaults. GPS drop-outs can be scheduled as [t0, t1]
windows, and wheel slip as [t0, t1, excess] windows: the wheels turn by `excess` more than the
ground passes under them (spinning on a wet patch), as the tachometers see it; the plant
itself keeps its no-slip dynamics. Deterministic given the seed.

The settings are in `vehicle_agent.sim.sensor_config`, the suite that samples them in
`vehicle_agent.sim.sensor_suite` (pydantic-free, so `vehicle_agent.accel` compiles it).
"""

from __future__ import annotations

from vehicle_agent.sim.sensor_config import DEG, SensorConfig
from vehicle_agent.sim.sensor_suite import SensorSuite

__all__ = ["DEG", "SensorConfig", "SensorSuite"]
