"""The closed-loop scenario file of `agbot sim` (JSON).

Keys: duration_s, control_hz, seed, sensors ("ideal" | "realistic"), static_friction, start
{x, y, theta}, disturbances {slope_deg, downhill_heading, drag_n, drag_start_s, gps_outages},
legs. A leg is flat JSON: its `type` ("point" | "line" | "arc"), its geometry, optional
potential gains (kp, kc, kth, ka, ...), optional controller gains (kd, ki, kd_min, kd_max,
v_ref, td, integral_p1_bound, friction_compensation) and, for points, a `tolerance`. Omitted
gains take the project's tuned defaults (`LEG_DEFAULTS`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from protocol import defaults as d
from protocol.control import ControllerSettings
from protocol.geometry import Pose2D
from protocol.potentials import (
    ArcPotential,
    LinePotential,
    PointPotential,
    Potential,
    potential_adapter,
)

_CONTROLLER_KEYS = set(ControllerSettings.model_fields)

# The project's tuned defaults per leg type (see README "Tuning"); a scenario overrides any.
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


class ScenarioLeg(BaseModel):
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
        out["potential"] = potential_adapter.validate_python(merged)
        return out


class Disturbances(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    slope_deg: float = Field(default=0.0, ge=0.0, lt=45.0)
    downhill_heading: float = 0.0
    drag_n: float = Field(default=0.0, ge=0.0)
    drag_start_s: float = Field(default=0.0, ge=0.0)
    gps_outages: list[tuple[float, float]] = Field(default_factory=list)
    # [t0, t1, excess]: the wheels turn by `excess` (0.2: 20 %) more than the ground passes
    wheel_slip: list[tuple[float, float, float]] = Field(default_factory=list)

    @model_validator(mode="after")
    def _outages(self) -> Disturbances:
        for a, b in self.gps_outages:
            if b <= a:
                raise ValueError(f"gps_outages: window [{a}, {b}] must end after it starts")
        for a, b, excess in self.wheel_slip:
            if b <= a:
                raise ValueError(f"wheel_slip: window [{a}, {b}] must end after it starts")
            if not 0.0 <= excess <= 5.0:
                raise ValueError(f"wheel_slip: excess {excess} must be within [0, 5]")
        return self


class Scenario(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    duration_s: float = Field(gt=0.0, le=24 * 3600)
    control_hz: float = Field(default=50.0, gt=0.0, le=2000.0)
    # RK4 steps of the plant per control tick (the inputs are held over the tick either way)
    plant_substeps: int = Field(default=1, ge=1, le=1000)
    seed: int = 0
    sensors: Literal["ideal", "realistic"] = "realistic"
    static_friction: bool = True
    start: Pose2D = Pose2D(x=0.0, y=0.0, theta=0.0)
    disturbances: Disturbances = Disturbances()
    legs: list[ScenarioLeg] = Field(min_length=1)
    description: str | None = None
    # Steer before driving: a leg that begins at rest first turns the wheel pair to within
    # this angle [rad] of its references with the propulsion off (None: drive at once, as the
    # thesis's simulations do).
    align_steering_rad: float | None = Field(default=None, gt=0.0, le=1.0)
    align_timeout_s: float = Field(default=10.0, gt=0.0)

    @classmethod
    def load(cls, path: str | Path) -> Scenario:
        return cls.model_validate(json.loads(Path(path).read_text(encoding="utf-8")))


def final_leg_stops(legs: list[ScenarioLeg]) -> list[ScenarioLeg]:
    """The last leg stops at its end: a path leg gets its fading pull."""
    last = legs[-1]
    pot = last.potential
    if isinstance(pot, LinePotential | ArcPotential) and not pot.stop_at_end:
        pot = pot.model_copy(update={"stop_at_end": True})
        legs = [*legs[:-1], last.model_copy(update={"potential": pot})]
    return legs


__all__ = [
    "LEG_DEFAULTS",
    "ArcPotential",
    "Disturbances",
    "LinePotential",
    "PointPotential",
    "Scenario",
    "ScenarioLeg",
    "Tolerance",
    "final_leg_stops",
]
