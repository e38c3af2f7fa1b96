"""Legs as the autopilot drives them: a potential, the controller settings for it and when it
counts as reached (`DriveLeg`, also the flat JSON legs of a scenario file), made from the
mission legs the base serves (`drive_leg`) and handed over one at a time (`LegFeed`)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from pydantic import BaseModel, ConfigDict, Field, model_validator

from protocol import defaults as d
from protocol.control import ControllerSettings
from protocol.geometry import Pose2D, wrap_angle
from protocol.mission import AtRest, MissionLeg, Travelled
from protocol.potentials import (
    ArcPotential,
    LinePotential,
    PointPotential,
    Potential,
    SumPotential,
    potential_adapter,
)
from protocol.vehicle import VehicleParams
from vehicle_agent.control.potentials import evaluate, layout_of, leg_end

if TYPE_CHECKING:
    from vehicle_agent.control.autopilot import Autopilot

_CONTROLLER_KEYS = set(ControllerSettings.model_fields)

# The project's tuned defaults per leg type (docs/model.md); a scenario overrides any.
LEG_DEFAULTS: dict[str, dict[str, Any]] = {
    "point": {**d.POINT_POTENTIAL, **d.POINT_CONTROLLER, "tolerance": d.POINT_TOLERANCE},
    "line": {**d.LINE_POTENTIAL, **d.PATH_CONTROLLER, "tolerance": d.PATH_TOLERANCE},
    "arc": {**d.ARC_POTENTIAL, **d.PATH_CONTROLLER, "tolerance": d.PATH_TOLERANCE},
}


class Tolerance(BaseModel):
    """When a point leg counts as reached: within `position` [m] and `heading` [rad] of the
    target and slower than `speed` [m/s]. A path leg that stops at its end is reached when its
    length is travelled, or when it has come to rest within `position` of its end (static
    friction stops it a little short of the fading pull's minimum)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    position: float = Field(default=0.05, gt=0)
    heading: float = Field(default=0.02, gt=0)
    speed: float = Field(default=0.02, gt=0)


class DriveLeg(BaseModel):
    """One leg: a potential, the controller settings for it and its completion tolerance."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    potential: Potential
    controller: ControllerSettings
    tolerance: Tolerance = Tolerance()
    name: str | None = None
    # a line leg along the crop rows: with a row camera its line follows the rows as sown
    follow_rows: bool = False

    @model_validator(mode="before")
    @classmethod
    def _split_flat(cls, data: Any) -> Any:
        if not isinstance(data, dict) or "potential" in data:
            return data
        flat = dict(data)
        kind = flat.get("type")
        if kind not in LEG_DEFAULTS:
            raise ValueError(f"leg type must be one of {sorted(LEG_DEFAULTS)}, got {kind!r}")
        merged = {**LEG_DEFAULTS[kind], **flat}
        if kind == "arc" and "kc" not in flat:
            merged["kc"] = d.ARC_KC[merged.get("form", "heading")]
        ctrl = {k: merged.pop(k) for k in list(merged) if k in _CONTROLLER_KEYS}
        out: dict[str, Any] = {"controller": ctrl}
        for k in ("tolerance", "name", "follow_rows"):
            if k in merged:
                out[k] = merged.pop(k)
        if kind != "point":
            merged.pop("max_pull", None)
        if kind != "arc" or merged.get("form", "heading") != "heading":
            merged.pop("curvature_feedforward", None)
            merged.pop("heading_pull_max", None)
        out["potential"] = potential_adapter.validate_python(merged)
        return out


def final_leg_stops(legs: list[DriveLeg]) -> list[DriveLeg]:
    """The last leg stops at its end: a path leg gets its fading pull."""
    last = legs[-1]
    pot = last.potential
    if isinstance(pot, LinePotential | ArcPotential) and not pot.stop_at_end:
        pot = pot.model_copy(update={"stop_at_end": True})
        legs = [*legs[:-1], last.model_copy(update={"potential": pot})]
    return legs


def drive_leg(leg: MissionLeg) -> DriveLeg:
    """The autopilot's form of a mission leg."""
    done = leg.done_when
    if isinstance(done, AtRest):
        tol = Tolerance(position=done.position, heading=done.heading, speed=done.speed)
    else:
        assert isinstance(done, Travelled)
        tol = Tolerance(position=done.position)
    return DriveLeg(
        potential=leg.potential,
        controller=leg.controller,
        tolerance=tol,
        name=f"{leg.seq}",
        follow_rows=leg.kind == "lane",
    )


class LegFeed:
    """Legs handed to an autopilot one at a time, as the base serves them."""

    def __init__(self, autopilot: Autopilot, first: int, clock: Callable[[], float]) -> None:
        self.autopilot = autopilot
        self.first = first
        self.clock = clock
        self.seq: int | None = None
        autopilot.waiting = True  # hold until the base serves a leg

    def begin(self, leg: MissionLeg) -> None:
        """Make `leg` the one being driven (the same one again: go on with it)."""
        ap = self.autopilot
        if self.seq is None:
            if leg.seq != self.first:
                # the base's record decides where a mission resumes (an ack lost in a
                # restart): start on the leg it serves
                ap.restart_with(drive_leg(leg), self.clock())
                self.first = leg.seq
            ap.hand_over(self.clock())
        elif leg.seq != self.seq:
            if ap.records[-1].end_s is None:
                raise ValueError(f"leg {leg.seq} asked for while leg {self.seq} is unfinished")
            ap.append_leg(drive_leg(leg), self.clock())
        self.seq = leg.seq

    def end(self) -> float | None:
        """When the leg being driven was completed, or None while it is not."""
        return self.autopilot.records[-1].end_s


def end_pose(potential: Potential, params: VehicleParams) -> Pose2D | None:
    """Where a vehicle that drove `potential` stands at its end: a point's target pose; a
    line's or resolved arc's end point, the body along the travel heading or, where the
    path's lane terms are least with the body turned round (a lane the 4WS vehicle drives
    backwards, its wheels' lane offsets mirrored), facing back along it. None for an arc
    whose start is resolved only when its leg begins."""
    end = leg_end(potential)
    if end is None:
        return None
    x, y, th = end
    first = potential.terms[0] if isinstance(potential, SumPotential) else potential
    if not isinstance(first, PointPotential):
        lay = layout_of(params)
        back = wrap_angle(th + math.pi)
        if evaluate(potential, (x, y, back), lay)[0] < evaluate(potential, (x, y, th), lay)[0]:
            th = back
    return Pose2D(x=x, y=y, theta=th)
