"""The crop-row camera: rows sown off the plan are followed as sown."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol.geometry import Point2D, Pose2D
from protocol.potentials import LinePotential
from protocol.vehicle import VehicleParams
from vehicle_agent.control.legs import DriveLeg
from vehicle_agent.estimation.rows import RowFollower, RowPattern, shifted
from vehicle_agent.sim.analysis import wheel_lane_offsets, wheel_positions
from vehicle_agent.sim.camera import SowingDrift, World
from vehicle_agent.sim.scenario import Scenario
from vehicle_agent.sim.simulator import Simulation

finite = st.floats(-50, 50)
angle = st.floats(-math.pi, math.pi)


# drifts inside the follower's gate (0.4 of the 0.5 m spacing) with room for the skew: a
# camera 2.5 degrees across the rows reads 0.2 m as 0.2002 m, which the gate rightly refuses
@given(finite, finite, angle, angle, st.floats(-0.19, 0.19))
def test_the_follower_recovers_a_drift_from_one_measurement(
    x: float, y: float, theta: float, heading: float, offset: float
) -> None:
    """With the estimate on the true pose, the shift is the rows' offset from the plan
    (wrapped to the spacing), whichever way the vehicle faces."""
    pattern = RowPattern(heading, 0.13, 0.5)
    world = World(heading=heading, row_offsets=[0.13], row_spacing=0.5)
    # no drift: the camera sees what the plan predicts
    meas = world.row_offset(x, y, theta)
    assert meas is not None
    off, ang = pattern.predict(x, y, theta)
    assert meas[0] == pytest.approx(off, abs=1e-9)
    assert math.sin(meas[1] - ang) == pytest.approx(0.0, abs=1e-9)
    drifted = World(
        heading=heading, row_offsets=[0.13], row_spacing=0.5, drift=SowingDrift(offset=offset)
    )
    f = RowFollower(pattern)
    shift = f.update(drifted.row_offset(x, y, theta), x, y, theta, 0.04)
    if abs(math.cos(theta - heading)) < 0.999:  # more than 2.6 degrees across the rows
        return  # the angle check refuses it or accepts it; only the shift matters along them
    assert shift is not None
    assert shift == pytest.approx(offset, abs=1e-9)


@given(finite, finite, angle, st.floats(-1, 1))
def test_shifted_moves_a_line_across_by_the_shift(x: float, y: float, h: float, d: float) -> None:
    line = LinePotential(origin=Point2D(x=x, y=y), heading=h, length=10.0)
    moved = shifted(line, d)
    dx, dy = moved.origin.x - x, moved.origin.y - y
    assert -math.sin(h) * dx + math.cos(h) * dy == pytest.approx(d, abs=1e-9)
    assert math.cos(h) * dx + math.sin(h) * dy == pytest.approx(0.0, abs=1e-9)
    assert moved.heading == h and moved.length == line.length


def _drive(camera: bool, drift: SowingDrift) -> tuple[np.ndarray, LinePotential]:
    line = LinePotential(origin=Point2D(x=0.0, y=0.0), heading=0.0, length=50.0, stop_at_end=True)
    pattern = RowPattern.of_lane(line, spacing=0.5, rows_straddled=2)
    world = World(heading=0.0, row_offsets=[pattern.phase], row_spacing=0.5, drift=drift)
    leg = DriveLeg.model_validate(
        {"type": "line", "origin": {"x": 0.0, "y": 0.0}, "heading": 0.0, "length": 50.0,
         "stop_at_end": True, "follow_rows": True}
    )  # fmt: skip
    scenario = Scenario(
        duration_s=70.0, seed=4, sensors="realistic", start=Pose2D(x=0, y=0, theta=0), legs=[leg]
    )
    sim = Simulation(scenario, rows=(world, pattern) if camera else None)
    return sim.run().telemetry, line


def _true_lane_offsets(tel: np.ndarray, line: LinePotential, drift: SowingDrift) -> np.ndarray:
    """Each wheel's offset from its inter-row lane as sown, (m, 4)."""
    params = VehicleParams()
    wx, _ = wheel_positions(tel[:, 1], tel[:, 2], tel[:, 3], params)
    out: np.ndarray = wheel_lane_offsets(tel, line, params) - drift.at(wx)
    return out


def test_rows_sown_10_cm_off_over_50_m_are_followed_with_the_camera_and_not_without() -> None:
    drift = SowingDrift(slope=0.10 / 50.0)  # the drill wandered off to 10 cm in 50 m
    results = {}
    for camera in (True, False):
        tel, line = _drive(camera, drift)
        moving = tel[tel[:, 1] > 2.0]  # after setting off
        results[camera] = float(np.abs(_true_lane_offsets(moving, line, drift)).max())
    assert results[True] < 0.02  # the wheels stay in the lanes as sown
    assert results[False] > 0.08  # on the plan's lines, they end up 10 cm off


def test_a_wandering_drill_is_followed_too() -> None:
    drift = SowingDrift(offset=0.04, amplitude=0.05, wavelength=25.0, phase=1.0)
    tel, line = _drive(True, drift)
    moving = tel[tel[:, 1] > 2.0]
    assert float(np.abs(_true_lane_offsets(moving, line, drift)).max()) < 0.02
