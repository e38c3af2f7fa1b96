"""The REST API's bodies: separate Create / Public models per resource, strict on input
(`extra="forbid"`: a misspelt field is a 422 naming it)."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Any, Literal, Self

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, field_validator, model_validator

from protocol.checks import Text, check_json
from protocol.plan import AbLine, MissionMode, SamplePattern

JobStatus = Literal[
    "draft", "planned", "scheduled", "running", "paused", "done", "aborted", "failed"
]
JobCommandName = Literal[
    "start", "pause", "resume", "abort", "emergency_stop", "clear_emergency_stop"
]


class _In(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


START_YEARS = (2000, 2100)  # a start outside these is a typing error (or a year 9999 probe)


def _longitudes(v: Any, out: list[float], depth: int = 0) -> list[float]:
    """The first numbers of every position in GeoJSON coordinates (checked already)."""
    if isinstance(v, list) and depth < 8:
        if v and all(isinstance(c, int | float) for c in v):
            out.append(float(v[0]))
        else:
            for item in v:
                _longitudes(item, out, depth + 1)
    return out


def check_geometry(v: dict[str, Any]) -> dict[str, Any]:
    """A GeoJSON object without bad text or numbers, on one side of the antimeridian (the
    planner's local frame is one UTM zone, which a field across 180 degrees is not in)."""
    check_json(v)
    geom = v.get("geometry") if v.get("type") == "Feature" else v
    coords = geom.get("coordinates") if isinstance(geom, dict) else None
    lons = _longitudes(coords, [])
    if lons and max(lons) - min(lons) > 180:
        raise ValueError(
            "the field crosses the antimeridian (180 degrees): give its parts on either side "
            "as separate fields"
        )
    return v


Geometry = Annotated[dict[str, Any], AfterValidator(check_geometry)]


def check_start(v: datetime | None) -> datetime | None:
    """A zoned time within START_YEARS, as UTC (SQLite keeps no offset: UTC reads back as the
    same instant on both databases)."""
    if v is None:
        return v
    if v.tzinfo is None:
        raise ValueError("start_at needs a time zone (e.g. 2027-04-01T06:00:00+02:00)")
    lo, hi = START_YEARS
    if not lo < v.year < hi:  # checked before the shift to UTC, which could overflow
        raise ValueError(f"start_at must lie between the years {lo} and {hi}")
    return v.astimezone(UTC)


class Token(BaseModel):
    access_token: str
    token_type: Literal["bearer"] = "bearer"
    expires_in: int = Field(description="seconds")


class UserCreate(_In):
    username: Text = Field(min_length=3, max_length=64, pattern=r"^[A-Za-z0-9_.@-]+$")
    password: Text = Field(min_length=8, max_length=256)
    role: Literal["farmer", "admin"] = "farmer"


class UserPublic(BaseModel):
    id: str
    username: str
    role: str
    created_at: datetime


class FieldCreate(_In):
    """A boundary as a GeoJSON Polygon or MultiPolygon geometry (or a Feature of one) in WGS84,
    longitude first; `holes` (obstacles, ponds) are subtracted."""

    name: Text = Field(min_length=1, max_length=200)
    boundary: Geometry
    holes: list[Geometry] = Field(default_factory=list, max_length=200)


class FieldUpdate(_In):
    """A new name, boundary or holes (each optional; holes replace the old ones). The
    geometry of a field that jobs were planned on cannot change (409): their plans and weed
    maps are on the old one."""

    name: Text | None = Field(default=None, min_length=1, max_length=200)
    boundary: Geometry | None = None
    holes: list[Geometry] | None = Field(default=None, max_length=200)


class FieldPublic(BaseModel):
    """A GeoJSON Feature: the boundary (holes as inner rings) with its properties."""

    type: Literal["Feature"] = "Feature"
    id: str
    geometry: dict[str, Any]
    properties: dict[str, Any]


class VehicleCreate(_In):
    id: str = Field(pattern=r"^[a-z0-9][a-z0-9_-]{0,62}$", description="its Zenoh key id")
    name: Text = Field(default="", max_length=200)

    @field_validator("id")
    @classmethod
    def _not_reserved(cls, v: str) -> str:
        if v in ("base", "router"):
            raise ValueError(f"{v!r} is the base station's own Zenoh user")
        return v


class VehicleCreated(BaseModel):
    """Returned once: the password is not stored, only its hash."""

    id: str
    name: str
    zenoh_user: str
    zenoh_password: str
    zenoh_active: bool = Field(
        default=True, description="the router takes them already (else once no job runs)"
    )
    agent_command: str = Field(
        default="", description="the command that runs its agent with these credentials"
    )


class VehiclePublic(BaseModel):
    id: str
    name: str
    connected: bool
    mode: str | None = None
    pose: tuple[float, float, float] | None = Field(
        default=None, description="x, y [m] in its job's local frame, heading [rad]"
    )
    battery: float | None = Field(default=None, description="charge left, 0..1")
    last_seen: datetime | None = Field(default=None, description="its last heartbeat")
    job_id: str | None = None
    job_name: str | None = None


class AdaptiveSampling(_In):
    prior_job_id: Text = Field(max_length=100)
    budget: int = Field(ge=1, le=10_000)


class SamplingCreate(_In):
    """Every `spacing_m` along the lanes, on every `every_lanes`-th lane or lanes about
    `across_m` apart (rounded to whole lanes); `pattern` staggered shifts every other sampled
    lane by half the spacing."""

    spacing_m: float = Field(default=20.0, gt=0, le=1000, allow_inf_nan=False)
    every_lanes: int = Field(default=4, ge=1, le=1000)
    across_m: float | None = Field(default=None, gt=0, le=1000, allow_inf_nan=False)
    pattern: SamplePattern = "grid"
    adaptive: AdaptiveSampling | None = None

    @model_validator(mode="after")
    def _one_step_across(self) -> Self:
        if self.across_m is not None and "every_lanes" in self.model_fields_set:
            raise ValueError("give at most one of every_lanes and across_m")
        return self


class JobCreate(_In):
    field_id: Text = Field(max_length=100)
    name: Text | None = Field(
        default=None, min_length=1, max_length=200, description="default: the field's, numbered"
    )
    row_spacing: float = Field(gt=0, le=5, allow_inf_nan=False)
    sowing_direction_deg: float | None = Field(
        default=None,
        ge=-360,
        le=360,
        description="a true bearing: degrees clockwise from true north",
        allow_inf_nan=False,
    )
    ab_line: AbLine | None = None
    headland_m: float = Field(default=4.0, ge=0, le=100, allow_inf_nan=False)
    sampling: SamplingCreate = Field(default_factory=SamplingCreate)
    mode: MissionMode = Field(
        default="sampling",
        description="sampling: drive only the lanes that hold samples; coverage: every lane",
    )
    speed: float = Field(default=1.0, gt=0, le=2.0, allow_inf_nan=False)
    start_at: Annotated[datetime | None, AfterValidator(check_start)] = None
    vehicle_id: Text | None = Field(default=None, max_length=100)

    @model_validator(mode="after")
    def _direction(self) -> Self:
        if (self.sowing_direction_deg is None) == (self.ab_line is None):
            raise ValueError("give exactly one of sowing_direction_deg and ab_line")
        return self


class JobUpdate(_In):
    name: Text = Field(min_length=1, max_length=200)


class JobPublic(BaseModel):
    id: str
    name: str
    field_id: str
    vehicle_id: str | None
    status: JobStatus
    stats: dict[str, Any] | None
    start_at: datetime | None
    legs_done: int
    legs_total: int
    commands: list[JobCommandName] = Field(description="the commands its status takes")
    stops: list[str] = Field(
        default_factory=list,
        description="why its vehicle holds, as the vehicle says (running or paused only): "
        "paused, link_lost, gps_lost, geofence, loop_stall, wheel_fault, emergency_stop, ...",
    )
    error: str | None
    created_at: datetime
    updated_at: datetime


class JobPreview(BaseModel):
    """A plan that is not stored: its statistics and the planner's GeoJSON (WGS84)."""

    stats: dict[str, Any]
    plan: dict[str, Any]


class JobCommand(_In):
    command: JobCommandName


class BaseMap(BaseModel):
    """The UI's base map: `offline` (the base station's own tiles), `online` (a tile URL
    template the browser fetches), or `none` (a plain background)."""

    kind: Literal["offline", "online", "none"]
    url: str | None = Field(default=None, description="a template with {z}, {x} and {y}")
    attribution: str = ""
    min_zoom: int = 0
    max_zoom: int = Field(default=19, description="the finest zoom with tiles of its own")
    # a list, not a 4-tuple: FastAPI writes a tuple as an OpenAPI 3.0 `items` array, which
    # 3.1 schema validators (schemathesis) refuse
    bounds: list[float] | None = Field(
        default=None,
        min_length=4,
        max_length=4,
        description="west, south, east, north [deg] of the tiles",
    )


class Health(BaseModel):
    status: Literal["ok"]
    version: str
    database: str
    zenoh: Literal["router", "client"] = Field(description="embedded router, or client of one")
    viewer_port: int | None = Field(
        default=None, description="the base station's viser 3D view, on this host"
    )
    rehearser: bool = Field(
        default=False, description="whether this base station rehearses jobs in simulation"
    )


class Metrics(BaseModel):
    bridge_rejections: dict[str, int] = Field(
        description="vehicle messages refused, by reason: undecodable, too_large, "
        "photo_foreign_mission, photo, event_detail_cut"
    )
    photos_half_sent: dict[str, int] = Field(description="per vehicle")
    photos_expired: int = Field(description="half-sent photos dropped after their timeout")
    login_clients: int = Field(description="clients with recent failed logins")
    login_refused_busy: int = Field(description="logins refused: too many hashes at once")
