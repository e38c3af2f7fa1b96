"""The hold at the end of a point leg: the integral released from the static friction it was
overcoming, so the vehicle stays where the leg was reached; given back on a plant without
static friction, where the integral was holding the slope (`test_scenarios`' fig. 7.5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench.attraction import POINT_VARIANTS, point_slope_case
from protocol.vehicle import VehicleParams
from vehicle_agent.control.autopilot import LegSequencer, released_integral
from vehicle_agent.control.legs import DriveLeg
from vehicle_agent.estimation.simple import Estimate
from vehicle_agent.model.kinematics import PAIR_12, geometry_of, kin_at
from vehicle_agent.sim.simulator import run_scenario

P = VehicleParams()
KD, KI = 12.0, 0.1


def _force(p_i: float) -> float:
    """The integral's force along a straight motion [N], (7.17) with p1 = 0."""
    kin = kin_at((0.0, 0.0, 0.0, 0.0), PAIR_12, geometry_of(P), (1.0, 0.0, 0.0))
    xx = sum(x * x for x in kin.x)
    return KD * KI * kin.upsilon * xx * p_i / P.r_w**2


def test_the_release_takes_off_the_static_friction_along_the_motion_and_no_more() -> None:
    kin = kin_at((0.0, 0.0, 0.0, 0.0), PAIR_12, geometry_of(P), (1.0, 0.0, 0.0))
    unit = 1.0 / _force(1.0)  # the integral state of 1 N
    for sign in (1.0, -1.0):
        # pushing 500 N: the four wheels' 4 tau_s0 / r_w = 202 N of it is taken off
        left = released_integral(sign * 500.0 * unit, KD, KI, kin, P)
        assert _force(left) == pytest.approx(sign * (500.0 - P.rolling_force_n))
        # pushing less than the friction: nothing is left
        assert released_integral(sign * 150.0 * unit, KD, KI, kin, P) == 0.0
    assert released_integral(3.0, KD, 0.0, kin, P) == 3.0  # no integral action: untouched


def test_a_point_on_the_slope_stays_where_it_was_reached() -> None:
    """The run the bench's heading missed on: the integral had wound up to the friction's
    edge, and the vehicle crept on 1.7 cm after the hold began, turning 0.2 deg about the
    held steering's ICR. Now it stays, within 1 cm and 0.2 deg of the target."""
    sc, (tx, ty, th) = point_slope_case(7, 2, **POINT_VARIANTS["with gravity feed-forward"])
    res = run_scenario(sc)
    end = res.leg_records[0].end_s
    assert end is not None and end < 40.0
    tel = res.telemetry
    k = int(np.searchsorted(res.column("t"), end))
    assert math.hypot(tel[-1, 1] - tel[k, 1], tel[-1, 2] - tel[k, 2]) < 1e-3
    assert abs(math.degrees(tel[-1, 3] - tel[k, 3])) < 0.01
    assert math.hypot(tel[-1, 1] - tx, tel[-1, 2] - ty) <= 0.01
    assert abs(math.degrees(math.remainder(tel[-1, 3] - th, 2 * math.pi))) <= 0.2


def _at(x: float, sigma: float) -> Estimate:
    """At rest at (x, 0) facing the target's heading, the position `sigma` [m] uncertain."""
    z = (0.0, 0.0, 0.0, 0.0)
    return Estimate(0.0, x, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, z, z, True, 0.0, 0.0, sigma)


def test_a_hold_is_left_for_a_push_not_for_the_estimates_noise() -> None:
    """The default point tolerance is 5 mm: twice it is 1 cm, which a vehicle held 8 mm off
    reads now and then with the RTK's noise (about 2 mm at rest)."""
    seq = LegSequencer([DriveLeg.model_validate({"type": "point", "target": {"x": 0, "y": 0}})])
    assert seq.leg.tolerance.position == 0.005
    assert not seq.outside_hold(_at(0.012, 0.002))
    assert seq.outside_hold(_at(0.02, 0.002))  # pushed 2 cm
    assert seq.outside_hold(_at(0.012, 0.0))  # an exact estimate: twice the tolerance
