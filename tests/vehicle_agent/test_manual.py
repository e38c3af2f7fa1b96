"""Manual driving on the simulated plant: the joystick's speed, crab and curvature are what
the vehicle does, and a stop overrides it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol import defaults as d
from protocol.vehicle import VehicleParams
from vehicle_agent.control.manual import ManualInput, ManualState, manual_step
from vehicle_agent.control.pbc import Measured
from vehicle_agent.model.kinematics import geometry_of, kin_at, steering_for_twist
from vehicle_agent.sim.scenario import Scenario
from vehicle_agent.sim.simulator import Simulation

HOLD = {
    "duration_s": 120,
    "start": {"x": 0, "y": 0, "theta": 0},
    "legs": [
        {
            "potential": {"type": "point", "target": {"x": 0, "y": 0, "theta": 0}}
            | d.POINT_POTENTIAL,
            "controller": d.POINT_CONTROLLER,
        }
    ],
}


def _drive(
    inp: ManualInput, seconds: float, sensors: str = "ideal"
) -> tuple[Simulation, np.ndarray]:
    """Drive `seconds` by the joystick; the true (t, x, y, theta) per tick."""
    sim = Simulation(Scenario.model_validate(HOLD | {"sensors": sensors}))
    sim.set_manual(inp, 0.0)
    rows = []
    for k in range(round(seconds / sim.dt)):
        sim.step(k)
        s = sim.state
        rows.append((k * sim.dt, s.x, s.y, s.theta))
    return sim, np.array(rows)


def _velocity(path: np.ndarray, since_s: float) -> tuple[np.ndarray, np.ndarray]:
    p = path[path[:, 0] >= since_s]
    dt = np.diff(p[:, 0])
    return np.diff(p[:, 1]) / dt, np.diff(p[:, 2]) / dt


def test_straight_ahead_at_the_asked_speed() -> None:
    _, path = _drive(ManualInput(speed=0.8), 12.0, sensors="realistic")
    vx, vy = _velocity(path, 6.0)
    speed = np.hypot(vx, vy)
    assert abs(np.median(speed) - 0.8) < 0.02  # the friction fed forward leaves little offset
    assert np.ptp(path[path[:, 0] > 6.0, 2]) < math.radians(1.0)  # heading kept
    assert abs(path[-1, 2]) < math.radians(1.0)


def test_a_curvature_drives_a_circle_of_its_radius() -> None:
    _, path = _drive(ManualInput(speed=0.5, curvature=0.2), 60.0)
    p = path[path[:, 0] > 10.0]
    # fit a circle: x^2 + y^2 = 2 a x + 2 b y + c
    a_mat = np.c_[2 * p[:, 1], 2 * p[:, 2], np.ones(len(p))]
    (a, b, c), *_ = np.linalg.lstsq(a_mat, p[:, 1] ** 2 + p[:, 2] ** 2, rcond=None)
    radius = math.sqrt(c + a * a + b * b)
    assert radius == pytest.approx(5.0, rel=0.02)
    assert (a, b) == pytest.approx((0.0, 5.0), abs=0.15)  # to the left of the start
    # the yaw rate is speed times curvature
    dtheta = np.diff(np.unwrap(p[:, 3])) / np.diff(p[:, 0])
    assert np.median(dtheta) == pytest.approx(0.1, rel=0.02)


def test_a_crab_angle_moves_sideways_without_turning() -> None:
    _, path = _drive(ManualInput(speed=0.5, crab=math.radians(30)), 15.0)
    vx, vy = _velocity(path, 8.0)
    direction = np.degrees(np.arctan2(np.median(vy), np.median(vx)))
    assert direction == pytest.approx(30.0, abs=0.5)
    assert abs(path[-1, 3]) < math.radians(0.5)


def test_backwards() -> None:
    _, path = _drive(ManualInput(speed=-0.5), 10.0)
    assert path[-1, 1] < -3.0 and abs(path[-1, 2]) < 0.05


def test_a_stop_overrides_the_joystick_and_the_legs_take_over_after() -> None:
    sim, _ = _drive(ManualInput(speed=1.0), 8.0)
    k0 = round(8.0 / sim.dt)
    sim.stop("brake")
    for k in range(k0, k0 + 100):
        sim.step(k)
    assert sim.est.speed < 0.02  # braked to rest within 2 s
    sim.release((k0 + 100) * sim.dt)
    sim.set_manual(None, (k0 + 100) * sim.dt)
    for k in range(k0 + 100, k0 + 100 + 60 * 50):
        sim.step(k)
    # the point leg at the origin drives it back
    assert math.hypot(sim.state.x, sim.state.y) < 0.1


def test_it_steers_first_and_then_drives() -> None:
    """From wheels straight, a 60 degree crab: no motion until they are near their angles."""
    _, path = _drive(ManualInput(speed=0.5, crab=math.radians(60)), 6.0)
    t_moving = path[np.hypot(path[:, 1], path[:, 2]) > 0.01, 0][0]
    assert t_moving > 0.5


@settings(max_examples=60, deadline=None)
@given(
    speed=st.floats(-1.5, 1.5),
    crab=st.floats(-1.5, 1.5),
    curvature=st.floats(-1.0, 1.0),
)
def test_the_references_realise_the_asked_twist(
    speed: float, crab: float, curvature: float
) -> None:
    """The four wheel angles are those of the twist (one ICR), and at the reached speed the
    wheel-speed references are the wheels' rolling speeds for it."""
    params = VehicleParams()
    twist = (math.cos(crab), math.sin(crab), curvature)
    beta = tuple(float(b) for b in steering_for_twist(twist, (0.0,) * 4, params))
    m = Measured(0.0, 0.0, 0.0, abs(speed), beta, (0.0,) * 4)  # type: ignore[arg-type]
    cmd, nxt = manual_step(m, ManualInput(speed, crab, curvature), ManualState(speed), params, 0.02)
    assert np.allclose(cmd.beta_ref, beta, atol=1e-9)
    # at the references, the kinematics' twist direction is the asked one
    kin = kin_at(list(beta), cmd.pair, geometry_of(params), twist)
    sig = np.array(kin.sigma)
    assert np.allclose(
        sig / np.linalg.norm(sig), np.array(twist) / np.linalg.norm(twist), atol=1e-6
    )
    # tau = -k (0 - w_ref) + friction: w_ref = X sigma v / r_w with |sigma_xy| = 1
    w_ref = np.array(kin.x) / kin.sxy * speed / params.r_w
    ff = params.tau_s0 * np.clip(w_ref / 0.2, -1, 1)
    assert np.allclose(np.array(cmd.tau), 30.0 * w_ref + ff, atol=1e-6)
    assert nxt.speed == speed
