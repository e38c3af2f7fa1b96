"""The autopilot's leg sequence: which leg is active, when it is reached, and the settings
its controller runs with; resolves arcs that start where the vehicle is.

Every tick runs it, so it is compiled beside the PBC (`vehicle_agent.accel`); the autopilot
takes the compiled class whenever it drives the compiled PBC.
"""

from __future__ import annotations

import math

from protocol.control import ControllerSettings
from protocol.geometry import wrap_angle
from protocol.potentials import ArcPotential, LinePotential, PointPotential, Potential
from vehicle_agent.control.legs import DriveLeg
from vehicle_agent.control.potentials import leg_end, path_end, path_length, progress
from vehicle_agent.estimation.simple import Estimate


class LegSequencer:
    """Which leg is active; resolves arcs that start where the vehicle is."""

    def __init__(self, legs: list[DriveLeg]) -> None:
        self.legs = legs
        self.index = 0
        self.potential: Potential = legs[0].potential
        self._fading = [leg.controller.model_copy(update={"v_ref": None}) for leg in legs]
        self._arc_travel = 0.0
        self._arc_prev: float | None = None
        self._can_fade = False
        self._stop_end: tuple[float, float, float] | None = None
        self._fade = 0.0

    @property
    def leg(self) -> DriveLeg:
        return self.legs[self.index]

    def begin(self, est: Estimate) -> None:
        pot = self.leg.potential
        if isinstance(pot, ArcPotential) and pot.start_angle is None:
            pot = pot.model_copy(
                update={"start_angle": math.atan2(est.y - pot.center.y, est.x - pot.center.x)}
            )
        self.potential = pot
        self._arc_travel = 0.0
        self._arc_prev = None
        # resolved once per leg, not per tick
        stops = isinstance(pot, LinePotential | ArcPotential) and pot.stop_at_end
        self._stop_end = path_end(pot) if stops else None
        self._fade = pot.fade_length if isinstance(pot, LinePotential | ArcPotential) else 0.0
        self._can_fade = (
            isinstance(pot, LinePotential | ArcPotential)
            and pot.stop_at_end
            and self.leg.controller.v_ref is not None
        )

    def reached(self, est: Estimate) -> bool:
        pot = self.potential
        if isinstance(pot, PointPotential):
            tol = self.leg.tolerance
            d = math.hypot(est.x - pot.target.x, est.y - pot.target.y)
            e = abs(wrap_angle(est.theta - pot.target.theta))
            return d <= tol.position and e <= tol.heading and est.speed <= tol.speed
        if isinstance(pot, ArcPotential):
            psi = math.atan2(est.y - pot.center.y, est.x - pot.center.x)
            if self._arc_prev is not None:
                self._arc_travel += pot.direction * wrap_angle(psi - self._arc_prev)
            self._arc_prev = psi
            return self._arc_travel >= pot.sweep or self._stopped_near_end(est)
        if isinstance(pot, LinePotential):
            return progress(pot, (est.x, est.y, est.theta)) >= path_length(
                pot
            ) or self._stopped_near_end(est)
        return False

    def _stopped_near_end(self, est: Estimate) -> bool:
        end = self._stop_end
        if end is None or self._remaining(est) > self._fade:
            return False  # not in the fading pull yet (a closed arc begins at its end)
        tol = self.leg.tolerance
        return est.speed <= tol.speed and math.hypot(est.x - end[0], est.y - end[1]) <= tol.position

    def _remaining(self, est: Estimate) -> float:
        """Path left to travel on a line or arc leg [m]."""
        pot = self.potential
        if isinstance(pot, LinePotential):
            return path_length(pot) - progress(pot, (est.x, est.y, est.theta))
        if isinstance(pot, ArcPotential):
            return pot.radius * (pot.sweep - self._arc_travel)
        return 0.0

    def settings(self, est: Estimate) -> ControllerSettings:
        """The leg's controller settings; inside the fading pull of a leg that stops, the
        adaptive damping is frozen (holding v_ref there would fight the fade)."""
        if self._can_fade and self._remaining(est) <= self._fade:
            return self._fading[self.index]
        return self.leg.controller

    def outside_hold(self, est: Estimate) -> bool:
        """True once a holding vehicle is more than twice its tolerance away from the end."""
        pot = self.potential
        tol = self.leg.tolerance
        target = leg_end(pot)
        if target is None:
            return False
        d = math.hypot(est.x - target[0], est.y - target[1])
        e = abs(wrap_angle(est.theta - target[2])) if isinstance(pot, PointPotential) else 0.0
        return d > 2.0 * tol.position or e > 2.0 * tol.heading

    def append(self, leg: DriveLeg) -> None:
        self.legs.append(leg)
        self._fading.append(leg.controller.model_copy(update={"v_ref": None}))

    def advance(self) -> bool:
        if self.index + 1 >= len(self.legs):
            return False
        self.index += 1
        return True
