"""What the farmer asks the planner for (the REST API will take the same models)."""

from __future__ import annotations

from typing import Any, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, model_validator


class AbLine(BaseModel):
    """An AB reference line in WGS84 (ISO 11783-10 guidance pattern): it fixes the sowing
    direction (A to B) and where the rows lie (a row passes through A)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    lon_a: float = Field(ge=-180, le=180)
    lat_a: float = Field(ge=-90, le=90)
    lon_b: float = Field(ge=-180, le=180)
    lat_b: float = Field(ge=-90, le=90)

    @model_validator(mode="after")
    def _distinct(self) -> Self:
        if (self.lon_a, self.lat_a) == (self.lon_b, self.lat_b):
            raise ValueError("the AB line's A and B are the same point")
        return self


class CropSpec(BaseModel):
    """Row spacing [m], which must be the vehicle's track divided by a whole number; the sowing
    direction (a true bearing: degrees clockwise from true north, not the map grid's) or an AB
    line; the headland width [m]."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    row_spacing: float = Field(gt=0, allow_inf_nan=False)
    sowing_direction_deg: float | None = Field(default=None, allow_inf_nan=False)
    ab_line: AbLine | None = None
    headland_m: float = Field(default=4.0, ge=0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _direction(self) -> Self:
        if (self.sowing_direction_deg is None) == (self.ab_line is None):
            raise ValueError("give exactly one of sowing_direction_deg and ab_line")
        return self


SamplePattern = Literal["grid", "staggered"]
MissionMode = Literal["sampling", "coverage"]


class SamplingSpec(BaseModel):
    """A regular design: every `spacing_m` along the lanes, on every `every_lanes`-th lane (or
    lanes about `across_m` apart, rounded to whole lanes); `pattern` "staggered" shifts every
    other sampled lane by half the spacing (the same samples leave a smaller largest gap). Or,
    with a prior weed map, `budget` samples placed where density or its uncertainty is
    high."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    spacing_m: float = Field(default=20.0, gt=0, allow_inf_nan=False)
    every_lanes: int = Field(default=4, ge=1)
    across_m: float | None = Field(default=None, gt=0, allow_inf_nan=False)
    pattern: SamplePattern = "grid"
    budget: int | None = Field(default=None, ge=1)
    min_separation_m: float = Field(default=5.0, ge=0)

    @model_validator(mode="after")
    def _one_step_across(self) -> Self:
        if self.across_m is not None and "every_lanes" in self.model_fields_set:
            raise ValueError("give at most one of every_lanes and across_m")
        return self

    def lane_step(self, track: float) -> int:
        """Every how many lanes a sampled one comes (`across_m` over the lane pitch, the
        vehicle's track, rounded; at least 1)."""
        if self.across_m is None:
            return self.every_lanes
        return max(1, round(self.across_m / track))


class PlanOptions(BaseModel):
    """speed: v_ref along lanes [m/s]; max_area_ha: larger fields are refused; margin_m: the
    clearance kept from holes and the boundary beyond half the vehicle's width; mode:
    "sampling" drives only the lanes that hold samples, "coverage" every lane (None: sampling
    when samples are asked for); max_samples: a sample design asking for more is refused."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    speed: float = Field(default=1.0, gt=0, le=3.0)
    max_area_ha: float = Field(default=1000.0, gt=0)
    margin_m: float = Field(default=0.3, ge=0)
    mode: MissionMode | None = None
    max_samples: int = Field(default=10_000, ge=1)

    @property
    def max_area_m2(self) -> float:
        return self.max_area_ha * 1e4


class FieldInput(BaseModel):
    """A field as the API receives it: a GeoJSON geometry (Polygon, MultiPolygon or a Feature)
    or WKT, in WGS84 (`crs` "wgs84", longitude first) or in a local metric frame ("local", x
    east, y north, metres); `holes` and `exclusions` (areas not to drive on or crop) are
    subtracted alike."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    geometry: dict[str, Any] | None = None
    wkt: str | None = None
    crs: Literal["wgs84", "local"] = "wgs84"
    holes: list[dict[str, Any]] = Field(default_factory=list)
    exclusions: list[dict[str, Any]] = Field(default_factory=list)
    name: str | None = None

    @model_validator(mode="after")
    def _one_source(self) -> Self:
        if (self.geometry is None) == (self.wkt is None):
            raise ValueError("give exactly one of geometry and wkt")
        return self
