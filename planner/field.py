"""Fields: the model and its validation.

A field lives in a local frame: the field's UTM zone (WGS84 / UTM, EPSG 326xx north or 327xx
south) shifted so that the boundary's centroid is the origin: x east, y north, metres. Geometry
inside the planner is shapely in that frame. Reading files and the API's input is `planner.io`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.validation import explain_validity

from geo import Projector

Loc = tuple[str | int, ...]
"""Where in the input a problem is, as pydantic says it: ("holes", 1), ("row_spacing",),
("sampling", "spacing_m"), ("feature",); () for the field as a whole."""


class FieldError(ValueError):
    """A problem with a field or the plan asked of it, in plain words for the person who
    supplied it; `loc` says which input it is about (each front end words it its own way: a
    CLI flag, a request's body key)."""

    def __init__(self, message: str, *, loc: Loc = ()) -> None:
        super().__init__(message)
        self.loc = loc


@dataclass(frozen=True)
class Field:
    """A field in the local frame: its boundary (holes as interiors) and the projector."""

    boundary: Polygon
    projector: Projector
    name: str | None = None

    @property
    def area_m2(self) -> float:
        return float(self.boundary.area)


@dataclass(frozen=True)
class Hole:
    """An area to cut out of a field (WGS84), named for messages, at `loc` in the input."""

    name: str
    geometry: BaseGeometry
    loc: Loc


def _check_lonlat(geom: BaseGeometry, what: str, loc: Loc) -> None:
    coords = np.array([c for part in _rings(geom) for c in part.coords])
    if coords.size == 0:
        raise FieldError(f"{what} has no coordinates", loc=loc)
    if not np.all(np.isfinite(coords)):
        raise FieldError(f"{what} has a coordinate that is not a finite number", loc=loc)
    bad = (np.abs(coords[:, 0]) > 180.0) | (np.abs(coords[:, 1]) > 90.0)
    if bad.any():
        lon, lat = coords[np.argmax(bad)][:2]
        raise FieldError(
            f"{what}: coordinate ({lon}, {lat}) is out of range for WGS84 longitude, latitude",
            loc=loc,
        )


def _rings(geom: BaseGeometry) -> Iterable[Any]:
    polys = geom.geoms if isinstance(geom, MultiPolygon) else [geom]
    for p in polys:
        if isinstance(p, Polygon):
            yield p.exterior
            yield from p.interiors


def one_polygon(geom: BaseGeometry, what: str, *, loc: Loc = ()) -> Polygon:
    """`geom` as one polygon (a MultiPolygon of one part is one), or FieldError."""
    if isinstance(geom, MultiPolygon):
        parts = [g for g in geom.geoms if not g.is_empty]
        if len(parts) != 1:
            raise FieldError(
                f"{what} has {len(parts)} separate parts; plan each part as its own field",
                loc=loc,
            )
        geom = parts[0]
    if not isinstance(geom, Polygon):
        raise FieldError(
            f"{what} must be a Polygon or MultiPolygon, not a {geom.geom_type}", loc=loc
        )
    return geom


def _validate(poly: Polygon, what: str, loc: Loc) -> None:
    if not poly.is_valid:
        why = explain_validity(poly)
        if "Self-intersection" in why or "Ring Self-intersection" in why:
            raise FieldError(f"{what} intersects itself ({why})", loc=loc)
        if "Hole lies outside shell" in why:
            raise FieldError(f"{what} has a hole outside its boundary ({why})", loc=loc)
        raise FieldError(f"{what} is not a valid polygon ({why})", loc=loc)


def _over_limit(area_m2: float, max_area_m2: float, what: str) -> None:
    if area_m2 > max_area_m2:
        raise FieldError(
            f"{what} is {area_m2 / 1e4:.1f} ha, over the limit of {max_area_m2 / 1e4:.0f} ha"
        )


def _cut(local: Polygon, hole: BaseGeometry, *, what: str, hole_what: str, loc: Loc) -> Polygon:
    """`local` minus a hole in the local frame, still one polygon."""
    if not local.intersects(hole):
        raise FieldError(f"{hole_what} lies outside the boundary", loc=loc)
    return one_polygon(local.difference(hole), f"{what} minus {hole_what}", loc=loc)


def build_field(
    boundary_wgs84: BaseGeometry,
    *,
    holes: Sequence[Hole] = (),
    name: str | None = None,
    max_area_m2: float = 1e7,
) -> Field:
    """Validate and project a WGS84 boundary and the holes to cut out of it."""
    what = f"field {name!r}" if name else "the field boundary"
    poly = one_polygon(boundary_wgs84, what)
    _check_lonlat(poly, what, ())
    ring = np.asarray(poly.exterior.coords)
    if np.linalg.matrix_rank(ring - ring.mean(axis=0), tol=1e-12) < 2:
        raise FieldError(f"{what} has zero area (its corners lie on one line)")
    _validate(poly, what, ())
    c = poly.centroid
    proj = Projector.for_point(float(c.x), float(c.y))
    local = one_polygon(proj.to_local(poly), what)
    if local.area < 1.0:
        raise FieldError(f"{what} has zero area ({local.area:.3g} m^2)")
    _over_limit(local.area, max_area_m2, what)
    for hole in holes:
        hw = f"hole {hole.name!r}"
        hp = one_polygon(hole.geometry, hw, loc=hole.loc)
        _check_lonlat(hp, hw, hole.loc)
        _validate(hp, hw, hole.loc)
        local = _cut(local, proj.to_local(hp), what=what, hole_what=hw, loc=hole.loc)
    return Field(boundary=shapely.normalize(local), projector=proj, name=name)


def local_field(
    boundary: BaseGeometry,
    *,
    holes: Sequence[Hole] = (),
    name: str | None = None,
    max_area_m2: float = 1e7,
) -> Field:
    """A field given in a local metric frame, its holes in the same frame (the API's `crs`
    "local"); the frame's origin is put where `local_polygon` puts it."""
    poly = one_polygon(boundary, "the field boundary")
    fld = local_polygon(_xy(poly.exterior), [_xy(r) for r in poly.interiors])
    local = fld.boundary
    for hole in holes:
        hp = one_polygon(hole.geometry, hole.name, loc=hole.loc)
        local = _cut(local, hp, what="the field", hole_what=hole.name, loc=hole.loc)
    _over_limit(local.area, max_area_m2, "the field")
    return Field(boundary=shapely.normalize(local), projector=fld.projector, name=name)


def _xy(ring: Any) -> list[tuple[float, float]]:
    return [(float(c[0]), float(c[1])) for c in ring.coords]


def local_polygon(
    coords: Sequence[tuple[float, float]],
    holes: Sequence[Sequence[tuple[float, float]]] = (),
) -> Field:
    """A field given directly in a local metric frame (tests, benchmarks): the frame's origin
    is put at an arbitrary but valid WGS84 point (0.5 deg E, 52 deg N)."""
    poly = Polygon(coords, holes)
    _validate(poly, "the field boundary", ())
    if poly.area < 1.0:
        raise FieldError(f"the field boundary has zero area ({poly.area:.3g} m^2)")
    if not math.isfinite(poly.area):
        raise FieldError("the field boundary has a coordinate that is not finite")
    return Field(
        boundary=shapely.normalize(poly), projector=Projector.for_point(0.5, 52.0), name="local"
    )
