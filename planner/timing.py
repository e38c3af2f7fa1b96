"""How long a mission takes: a model of what the vehicle does on each leg.

Lanes are driven at the path controller's v_ref. A lane leg begun at rest (after a sample or
a point move) first aligns the steering and gains speed; one that stops (at a sample) fades
its pull over its last `fade_length` metres and ends once at rest, then the photo is taken.
Point legs (turns and transitions through the headland) pass their navigation corners at
about the speed the capped pull and the damping settle on, and come to rest at the last one
as the point potential's spring and the point controller's damping let them (measured).

The physics gives the form and the limits: the traction limit a_max = n (D1 V_max - tau_s0) /
(r_w M_eff) and the braking distance v^2 / (2 a_brake) from the vehicle's parameters, the
fade from the lane legs' potentials. The constants of `Calibration` were fitted to the
closed-loop simulator (realistic sensors, static friction) leg by leg by
`python -m bench.time_model`, which prints the fit and its residuals; `bench.time_model` also
compares whole missions with `agbot field-sim`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from protocol.vehicle import VehicleParams


class Piece(Protocol):
    """A leg as the time model sees it (`planner.legs.PathPiece`)."""

    @property
    def kind(self) -> str: ...
    @property
    def path(self) -> list[tuple[float, float]]: ...
    @property
    def stops(self) -> bool: ...


@dataclass(frozen=True)
class Calibration:
    """The simulator's vehicle under the project's leg defaults (protocol.defaults), measured
    and fitted by `python -m bench.time_model calibrate` (which prints these)."""

    # a lane begun at rest reaches v_ref as a constant acceleration of this would [m/s^2]
    lane_accel: float = 1.293
    # steering aligned before a lane begun at rest moves off [s]
    align_s: float = 0.052
    # a stopping lane leg: its fade costs this fraction of fade_length / v_ref more than
    # cruising through it, and it is done this long after [s]
    fade_factor: float = 2.330
    rest_s: float = 0.316
    # a point move sideways off a lane's end to rest: (length [m], seconds), measured; a
    # spring-damper pull settles in a time that is not linear in the distance
    point_stop: tuple[tuple[float, float], ...] = (
        (1.0, 6.2), (2.0, 7.24), (3.0, 8.2), (4.0, 9.08), (6.0, 11.84), (8.0, 13.88),
        (12.0, 18.52), (16.0, 23.0), (24.0, 32.24), (32.0, 41.42), (64.0, 78.0),
    )  # fmt: skip
    # a passed corner's leg: speed [m/s] and what passing costs [s]
    pass_speed: float = 0.877
    pass_s: float = 0.931


@dataclass(frozen=True)
class TimeModel:
    """Times [s] of lanes, moves and whole legs for `speed` [m/s] along the lanes."""

    speed: float
    accel: float  # a lane's start from rest [m/s^2]
    align_s: float
    fade_factor: float
    rest_s: float
    point_stop: tuple[tuple[float, float], ...]
    pass_speed: float
    pass_s: float
    photo_s: float  # the camera's exposure and read-out at a sample

    @classmethod
    def of(
        cls,
        params: VehicleParams,
        *,
        speed: float,
        photo_s: float = 0.0,
        calibration: Calibration | None = None,
    ) -> TimeModel:
        c = calibration or Calibration()
        # the fit is for the default vehicle: a weaker drive than it accelerates no faster
        accel = min(c.lane_accel, 0.9 * traction_limit(params, speed=0.0))
        return cls(
            speed=speed,
            accel=accel,
            align_s=c.align_s,
            fade_factor=c.fade_factor,
            rest_s=c.rest_s,
            point_stop=c.point_stop,
            pass_speed=c.pass_speed,
            pass_s=c.pass_s,
            photo_s=photo_s,
        )

    def lane_s(self, length: float) -> float:
        """A lane driven through at speed [s] (its stops and start are `leg_s`'s)."""
        return length / self.speed

    def transit_s(self, length: float) -> float:
        """A point move of `length` [m] that ends at rest (its corners not counted) [s]."""
        return self._to_rest(length)

    def transits_s(self, lengths: np.ndarray) -> np.ndarray:
        """`transit_s` of each of an array of lengths."""
        d = np.array([0.0] + [p[0] for p in self.point_stop])
        t = np.array([0.0] + [p[1] for p in self.point_stop])
        lengths = np.maximum(np.asarray(lengths, dtype=float), 0.0)
        slope = (t[-1] - t[-2]) / (d[-1] - d[-2])
        beyond = t[-1] + slope * (lengths - d[-1])
        return np.asarray(np.where(lengths > d[-1], beyond, np.interp(lengths, d, t)))

    def _to_rest(self, length: float) -> float:
        table = self.point_stop
        if length <= table[0][0]:
            return table[0][1] * max(length, 0.0) / table[0][0]
        for (d0, t0), (d1, t1) in itertools.pairwise(table):
            if length <= d1:
                return t0 + (t1 - t0) * (length - d0) / (d1 - d0)
        (d0, t0), (d1, t1) = table[-2], table[-1]  # on at the longest moves' pace
        return t1 + (t1 - t0) * (length - d1) / (d1 - d0)

    def leg_s(self, kind: str, length: float, *, stops: bool, from_rest: bool) -> float:
        """One leg [s]: a lane leg of `length` [m] begun at rest or at speed, stopping or not;
        a point leg to its corner (`stops`: the last, settled at)."""
        if kind != "lane":
            return self._to_rest(length) if stops else length / self.pass_speed + self.pass_s
        v, a = self.speed, self.accel
        t = length / v
        if from_rest:
            t += self.align_s + v / (2.0 * a)
        if stops:
            fade = min(2.0, max(0.2, 0.5 * length))  # as planner.legs fades a stopping lane
            t += self.fade_factor * fade / v + self.rest_s + self.photo_s
        if from_rest and stops:
            # too short to reach speed: accelerate and brake, the fade's pull the limit
            t = max(t, self.align_s + 2.0 * math.sqrt(length / a) + self.rest_s + self.photo_s)
        return t

    def legs_s(self, pieces: Sequence[Piece]) -> float:
        """A mission's legs in order [s]; the vehicle sets off at rest."""
        total = 0.0
        at_rest = True
        for p in pieces:
            length = math.dist(p.path[0], p.path[-1])
            total += self.leg_s(p.kind, length, stops=p.stops, from_rest=at_rest)
            at_rest = p.stops
        return total


def traction_limit(params: VehicleParams, *, speed: float) -> float:
    """The largest acceleration the drive gives at `speed` on flat ground [m/s^2]: every wheel
    at full voltage less its back-emf and static friction, over the mass with the wheels'
    inertia."""
    n = len(params.wheels)
    torque = params.d1 * params.voltage_max - params.d2 * speed / params.r_w - params.tau_s0
    m_eff = params.mass + n * params.j_w_phi / params.r_w**2
    return max(0.0, n * torque / (params.r_w * m_eff))


def braking_distance_m(params: VehicleParams, *, speed: float) -> float:
    """How far the vehicle runs from `speed` [m/s] to rest braking as hard as its drive can
    (full reverse voltage, static friction helping)."""
    n = len(params.wheels)
    torque = params.d1 * params.voltage_max + params.tau_s0
    m_eff = params.mass + n * params.j_w_phi / params.r_w**2
    return speed**2 / (2.0 * n * torque / (params.r_w * m_eff))
