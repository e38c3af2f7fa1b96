"""The simulated crop-row camera: what it sees of the rows as sown, sampled at its rate.

Plain floats: the module is compiled with the simulator's hot path (`vehicle_agent.accel`).
`World.row_offset` (`vehicle_agent.sim.camera`) takes its geometry from `nearest_row` and
`seen_from`; `RowCamera.sample` runs the same on a world without drift (every drift term
zero: the drift adds exactly 0.0) and asks the world itself otherwise.
"""

from __future__ import annotations

import math
from typing import Any, Final

from vehicle_agent.model.kinematics import round_half_even
from vehicle_agent.sim.sensor_suite import Noise

_HALF_PI: Final = math.pi / 2


def nearest_row(across: float, phase: float, spacing: float) -> float:
    """Where across the rows the nearest row lies, the rows at phase + k spacing [m]."""
    # round_half_even: `round`'s integer (compiled, round is a Python call)
    return phase + round_half_even((across - phase) / spacing) * spacing


def seen_from(
    row: float, across: float, theta: float, heading: float, drift_angle: float
) -> tuple[float, float]:
    """The row at `row` across (`across`: the camera's own place across, `heading`: the rows'
    direction, `drift_angle`: their angle to it there) as a downward camera facing `theta`
    sees it: its distance to the camera's left [m] and its direction in the body frame."""
    # the row's left normal against the body's y axis: +1 driving with the rows, -1 against
    sign = 1.0 if math.cos(theta - heading) >= 0.0 else -1.0
    angle = heading + drift_angle - theta
    angle = (angle + _HALF_PI) % math.pi - _HALF_PI
    return sign * (row - across), angle


class RowCamera:
    """A row camera over `world` (a `vehicle_agent.sim.camera.World`) sampling every `every`
    control ticks of `dt` [s], each sample with `noise`'s draws times `sigmas` (distance [m],
    angle [rad]; (0, 0): none drawn)."""

    def __init__(
        self, world: Any, every: int, dt: float, noise: Noise, sigmas: tuple[float, float]
    ) -> None:
        self._world = world
        self._every = every
        self._period = every * dt
        self._noise = noise
        self._sigma_off = sigmas[0]
        self._sigma_ang = sigmas[1]
        h = float(world.heading)
        self._heading = h
        self._cos = math.cos(h)
        self._sin = math.sin(h)
        spacing = world.row_spacing
        self._plain = bool(world.drift_free) and spacing is not None and len(world.row_offsets) > 0
        self._spacing = float(spacing) if spacing is not None else 0.0
        self._phase = float(world.row_offsets[0]) if self._plain else 0.0

    def sample(
        self, k: int, x: float, y: float, theta: float
    ) -> tuple[tuple[float, float] | None, float] | None:
        """The sample at control tick `k` from the true pose, and the time since the last,
        if the camera takes one this tick."""
        if k % self._every != 0:
            return None
        if self._plain:
            # compiled, the sample stays two unboxed floats until returned
            across = -self._sin * x + self._cos * y - 0.0
            row = nearest_row(across, self._phase, self._spacing)
            seen = seen_from(row, across, theta, self._heading, 0.0)
            return (self._noisy(seen) if self._sigma_off > 0.0 else seen), self._period
        meas: tuple[float, float] | None = self._world.row_offset(x, y, theta)
        if meas is not None and self._sigma_off > 0.0:
            meas = self._noisy(meas)
        return meas, self._period

    def _noisy(self, meas: tuple[float, float]) -> tuple[float, float]:
        """`meas` with the camera's noise added (the distance's draw first)."""
        n = self._noise
        e0 = n.draw()
        e1 = n.draw()
        return (meas[0] + self._sigma_off * e0, meas[1] + self._sigma_ang * e1)
