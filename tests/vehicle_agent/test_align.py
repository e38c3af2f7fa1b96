"""Steer before driving: a leg begun at rest turns its wheels first, then drives."""

from __future__ import annotations

import numpy as np

from protocol import defaults as d
from protocol.potentials import LinePotential
from protocol.vehicle import VehicleParams
from vehicle_agent.sim.analysis import wheel_lane_offsets
from vehicle_agent.sim.scenario import Scenario
from vehicle_agent.sim.simulator import Simulation

# a crab turn 1 m sideways (wheels at 90 degrees), then a lane straight ahead (wheels at 0)
TURN_THEN_LANE = {
    "duration_s": 40,
    "start": {"x": 0, "y": 0, "theta": 0},
    "legs": [
        {
            "potential": {"type": "point", "target": {"x": 0, "y": 1.0, "theta": 0}}
            | d.POINT_POTENTIAL,
            "controller": d.POINT_CONTROLLER,
            "tolerance": {"position": 0.05, "heading": 0.02, "speed": 0.05},
        },
        {
            "potential": {
                "type": "line",
                "origin": {"x": 0, "y": 1.0},
                "heading": 0,
                "length": 12,
                "lane_offsets": [0.5, 0.5, -0.5, -0.5],
                "stop_at_end": True,
            }
            | d.LINE_POTENTIAL,
            "controller": d.PATH_CONTROLLER | {"v_ref": 1.0},
        },
    ],
}


def _run(align: float | None, **lane: object) -> tuple[Simulation, np.ndarray]:
    """The turn then the lane; `lane`: controller settings over the lane leg's defaults."""
    legs = list(TURN_THEN_LANE["legs"])  # type: ignore[call-overload]
    legs[1] = legs[1] | {"controller": legs[1]["controller"] | lane}
    sc = TURN_THEN_LANE | {"legs": legs, "align_steering_rad": align}
    sim = Simulation(Scenario.model_validate(sc))
    res = sim.run()
    assert all(r.end_s is not None for r in res.leg_records)
    lane_pot = res.legs[1].potential
    assert isinstance(lane_pot, LinePotential)
    on_lane = res.telemetry[res.column("leg") == 1]
    return sim, np.abs(wheel_lane_offsets(on_lane, lane_pot, VehicleParams()))


def test_aligning_first_keeps_the_wheels_in_their_lanes_and_driving_at_once_does_not() -> None:
    """With the thesis's propulsion, which pushes along whatever direction the wheels give."""
    thesis = {"aligned_propulsion": False}
    aligned_sim, aligned = _run(0.05, **thesis)
    _, direct = _run(None, **thesis)
    # how far off the lane the turn left it (its 5 cm tolerance, on the estimate)
    entry = aligned[:3].max()
    assert entry <= 0.055
    # aligned: the wheels never leave the lane by more than they entered it
    assert aligned.max() <= entry + 0.005
    # straight away: the wheels swing out while they turn from crab to straight
    assert direct.max() > 2 * aligned.max()
    assert direct.max() > 0.08
    assert aligned_sim.align_s > 0.5  # it did stop to steer


def test_aligned_propulsion_keeps_the_wheels_in_their_lanes_without_stopping_to_steer() -> None:
    """The tuned defaults push only with the part of the pull the wheels' direction will keep:
    driving at once, the vehicle does not swing out while the wheels turn to the lane."""
    sim, direct = _run(None)
    assert sim.align_s == 0.0
    assert direct.max() <= direct[:3].max() + 0.005
    assert direct.max() < 0.055


def test_the_vehicle_stays_put_while_it_aligns() -> None:
    sim = Simulation(Scenario.model_validate(TURN_THEN_LANE | {"align_steering_rad": 0.05}))
    moved = []
    k = 0
    sim.step(k)
    while sim.align_until is not None or k == 0:
        x0, y0 = sim.state.x, sim.state.y
        k += 1
        sim.step(k)
        moved.append(np.hypot(sim.state.x - x0, sim.state.y - y0))
    assert len(moved) > 10 and max(moved[:-1]) < 1e-3
