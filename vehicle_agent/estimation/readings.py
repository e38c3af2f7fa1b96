"""What the vehicle's sensors deliver at a control tick, whatever produces it: the simulated
sensors (`vehicle_agent.sim.sensors`) or the hardware drivers (`vehicle_agent.platforms`).
The estimators consume these, and never the simulator."""

from __future__ import annotations

from typing import NamedTuple


class GpsFix(NamedTuple):
    """A position/velocity fix valid at time `t_valid` (earlier than delivery by the latency)."""

    t_valid: float
    x: float
    y: float
    vx: float
    vy: float


class GnssHeading(NamedTuple):
    """A dual-antenna GNSS heading [rad] (the baseline between the two antennas, along the
    body's x axis), valid at time `t_valid` like the fix it comes with."""

    t_valid: float
    heading: float


class Readings(NamedTuple):
    """Sensor outputs at one control tick; None where a sensor gave no new sample."""

    t: float
    gps: GpsFix | None
    gps_available: bool
    compass: float | None
    gyro: float | None
    beta: tuple[float, float, float, float]
    phidot: tuple[float, float, float, float]
    radar: float | None
    tilt: tuple[float, float] | None  # (pitch, roll) [rad]: nose up, left side up positive
    gnss_heading: GnssHeading | None = None  # where the receiver has two antennas
