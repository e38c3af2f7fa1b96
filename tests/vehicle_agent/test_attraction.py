"""A fast subset of `bench.attraction`: every leg type from starts far off its path and heading
converges, without a speed reversal after the first 5 s, its steering loops never asked to
turn faster than their rate limit; and the figures of issue 14 that it fixed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench.attraction import (
    Case,
    cases,
    converged_at,
    max_ref_rate,
    point_slope_case,
    reversals,
    scenario,
    simulate,
)
from protocol.potentials import ArcPotential
from protocol.vehicle import VehicleParams
from vehicle_agent.sim.analysis import arc_errors
from vehicle_agent.sim.scenario import Scenario
from vehicle_agent.sim.simulator import Simulation, run_scenario

P = VehicleParams()
# the steering loops' limit, seen through the encoders' quantisation (0.0144 deg)
RATE = P.steer_rate_max + P.steer_gain * math.radians(0.0144)

# (kind, offset [m], heading [deg]): the slowest and the hardest of the sweep, and the traps
# issue 14 found (the (8.2) arc started on the circle 90 deg off its tangent rocked for 30 s)
HARD = [
    ("point", 0.0, 180.0),  # a half turn on the spot
    ("point", 3.0, 135.0),
    ("line", 3.0, 180.0),  # backwards onto the lane: the slowest of the sweep
    ("line", 2.0, 90.0),
    ("arc_inter_row", 3.0, 45.0),
    ("arc_heading", 0.0, 90.0),  # the issue's trap
    ("arc_heading", 1.0, 225.0),  # rocked 27 times before the fix
    ("arc_heading", 2.0, 180.0),
]


@pytest.mark.parametrize(("kind", "offset", "heading"), HARD)
def test_a_far_start_converges_without_reversing_within_the_steering_rate(
    kind: str, offset: float, heading: float
) -> None:
    case = Case(kind, offset, heading, seed=7)
    run = simulate(case)
    assert converged_at(run, kind) is not None
    assert reversals(run) == 0
    assert max_ref_rate(run) <= RATE


def test_the_sweeps_line_started_3_m_off_facing_against_it_turns_round_and_converges() -> None:
    """The sweep's own run (its seed): with each wheel's lane term capped on its own it drove
    backwards along the line for the whole 40 s, 0.69 m off it, on a plateau of the potential
    (docs/controller.md). It must reach the line, turn round on it and converge, never
    reversing its motion after 5 s."""
    case = next(c for c in cases() if (c.kind, c.offset_m, c.heading_deg) == ("line", 3.0, 180.0))
    run = simulate(case)
    assert converged_at(run, "line") is not None
    assert reversals(run) == 0
    assert max_ref_rate(run) <= RATE


def test_the_thesis_steering_rocks_in_the_trap_the_feasible_steering_avoids() -> None:
    """The same start with (7.13) per wheel and the thesis's propulsion: it reverses again and
    again, and asks the steering loops for far more than they can do. (The issue's own trap:
    with the EKF's estimate the 1 m, 225 deg start no longer traps the thesis's steering.)"""
    case = next(c for c in cases() if (c.kind, c.offset_m, c.heading_deg) == HARD[5])
    thesis = {"feasible_steering": False, "aligned_propulsion": False}
    sc = scenario(case)
    leg = sc.legs[0]
    leg = leg.model_copy(
        update={
            "controller": leg.controller.model_copy(update=thesis),
            "potential": leg.potential.model_copy(update={"heading_pull_max": None}),
        }
    )
    sim = Simulation(sc.model_copy(update={"legs": [leg]}), stop_last=False)
    res = sim.run()
    t, p1 = res.column("t"), res.column("p1")
    sense = np.sign(p1[(t > 5.0) & (np.abs(p1) > 0.5)])
    assert np.count_nonzero(np.diff(sense)) >= 5
    asked = P.steer_gain * np.abs(res.diagnostics[:, 9:13] - res.telemetry[:, 6:10])
    assert asked.max() > 10 * RATE


def test_the_issues_arc_drives_its_whole_circle_and_stops_at_its_end() -> None:
    """Issue 14's JSON as `agbot sim` runs it: a closed arc begun at rest at its own end point
    drives round (it used to count as reached at once) and stops there, on the circle."""
    sc = Scenario.model_validate(
        {
            "duration_s": 45,
            "start": {"x": 4, "y": -3, "theta": -1.5708},
            "legs": [
                {
                    "type": "arc",
                    "center": {"x": 4, "y": 2},
                    "radius": 5,
                    "clockwise": True,
                    "form": "heading",
                    "v_ref": 1,
                }
            ],
        }
    )
    res = run_scenario(sc)
    end = res.leg_records[0].end_s
    assert end is not None and 30.0 < end < 40.0
    t, p1 = res.column("t"), res.column("p1")
    sense = np.sign(p1[(t > 5.0) & (np.abs(p1) > 0.5)])
    assert np.count_nonzero(np.diff(sense)) == 0
    pot = res.legs[0].potential
    assert isinstance(pot, ArcPotential)
    er, eh = arc_errors(
        res, pot.model_copy(update={"start_angle": -math.pi / 2}), (t > 10) & (t < end)
    )
    assert np.sqrt(np.mean(er**2)) < 0.015 and np.degrees(np.sqrt(np.mean(eh**2))) < 1.0


@pytest.mark.parametrize(("direction", "heading"), [(2, 0), (3, 1), (6, 2)])
def test_a_point_on_the_slope_from_rest_does_not_wind_up(direction: int, heading: int) -> None:
    """15 m away on a 5 deg slope, integral action only: it starts once the pull is small and
    the vehicle slow, so it stops within 5 cm past the target (the integral wound up from
    t = 0 to about 600, and the vehicle went up to 4.8 m past it) and settles within 1 cm and
    0.2 deg."""
    sc, (tx, ty, th) = point_slope_case(direction, heading)
    res = run_scenario(sc)
    tel = res.telemetry
    u = np.array([tx, ty]) / math.hypot(tx, ty)
    past = tel[:, 1] * u[0] + tel[:, 2] * u[1] - math.hypot(tx, ty)
    assert past.max() <= 0.05
    assert math.hypot(tel[-1, 1] - tx, tel[-1, 2] - ty) <= 0.01
    assert abs(math.degrees(math.remainder(tel[-1, 3] - th, 2 * math.pi))) <= 0.2
    k = np.flatnonzero(res.column("p_i"))[0]  # integral action started here
    assert math.hypot(tel[k, 1] - tx, tel[k, 2] - ty) < 0.3
