"""A mission: the ordered potential-function legs the base station serves to the vehicle.

`mission_id` is the sha256 of the mission's canonical JSON without the id itself, so the same
plan always has the same id and any change gives a new one; the base station names the job in
`run`, so two runs of one plan are two missions.
"""

from __future__ import annotations

import hashlib
import json
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from protocol.control import ControllerSettings
from protocol.geometry import Pose2D
from protocol.potentials import Potential

MISSION_SCHEMA_VERSION = 1


class _Data(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class LocalFrame(_Data):
    """The local metric frame (x east, y north) the mission's geometry is expressed in:
    `crs` (an EPSG code or PROJ string) shifted so that `origin_lon/lat` is (0, 0)."""

    crs: str
    origin_lon: float
    origin_lat: float
    origin_easting: float
    origin_northing: float


class Travelled(_Data):
    """Done when the path's length has been travelled (or the vehicle stopped within
    `position` of its end, for a leg that stops)."""

    type: Literal["travelled"] = "travelled"
    length: float = Field(gt=0)
    position: float = Field(default=0.1, gt=0)


class AtRest(_Data):
    """Done when within `position` [m] and `heading` [rad] of the target, slower than `speed`."""

    type: Literal["at_rest"] = "at_rest"
    position: float = Field(default=0.05, gt=0)
    heading: float = Field(default=0.02, gt=0)
    speed: float = Field(default=0.05, gt=0)


DoneWhen = Annotated[Travelled | AtRest, Field(discriminator="type")]


class PhotoAction(_Data):
    """At the leg's end the vehicle is at rest: trigger the camera for this sample."""

    type: Literal["photo"] = "photo"
    sample_id: str


LegKind = Literal["lane", "turn", "transition"]


class MissionLeg(_Data):
    seq: int = Field(ge=0)
    kind: LegKind
    potential: Potential
    controller: ControllerSettings
    done_when: DoneWhen
    actions: list[PhotoAction] = Field(default_factory=list)


class Waypoint(_Data):
    """A point the route visits: a sample (photo) or a navigation point; local x, y [m]."""

    id: str
    kind: Literal["sample", "navigation"]
    x: float
    y: float
    seq: int = Field(ge=0, description="the leg that ends here")


class MissionStats(_Data):
    """`mode`: "sampling" drives the `lanes_driven` lanes (of the field's `lanes`) that hold
    samples, "coverage" every lane; a mission planned before modes is a coverage one.
    `covered_area_m2`: under the swaths of the lanes driven."""

    mode: Literal["sampling", "coverage"] = "coverage"
    cropped_area_m2: float
    covered_area_m2: float
    coverage: float
    path_length_m: float
    estimated_time_s: float
    samples: int
    turns: int
    transitions: int
    lanes: int
    lanes_driven: int | None = Field(default=None, description="None: planned before modes")
    cells: int
    wheel_crossings_in_crop: int


class Geofence(_Data):
    """Where the vehicle's centre may be: inside the field's outer boundary (local x, y [m],
    a closed or open ring) grown by `margin` [m]. Beyond it the agent stops."""

    boundary: list[tuple[float, float]] = Field(min_length=3)
    margin: float = Field(default=1.0, ge=0)


class Mission(_Data):
    schema_version: int = MISSION_SCHEMA_VERSION
    mission_id: str = ""
    frame: LocalFrame
    legs: list[MissionLeg]
    waypoints: list[Waypoint]
    stats: MissionStats
    geofence: Geofence | None = None
    set_off: Pose2D | None = Field(default=None, description="where the vehicle sets off")
    run: str | None = Field(
        default=None,
        description="the job this is a run of: the same plan run again (next week's mapping of "
        "the field) is another mission, with its own id and progress",
    )

    def content_hash(self) -> str:
        # without a run the id is the plan's alone (as before runs were named)
        skip = {"mission_id"} if self.run is not None else {"mission_id", "run"}
        # pydantic's JSON read back is model_dump(mode="json") (floats print shortest and
        # parse back exact), at a fraction of the time for a plan's thousands of legs
        body = json.loads(self.model_dump_json(exclude=skip))
        canonical = json.dumps(body, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(canonical.encode()).hexdigest()

    def with_id(self) -> Mission:
        return self.model_copy(update={"mission_id": self.content_hash()})
