"""Fields: reading GeoJSON or WKT in WGS84, validating, projecting to a local metric frame.

The local frame is the field's UTM zone (WGS84 / UTM, EPSG 326xx north or 327xx south) shifted
so that the boundary's centroid is the origin: x east, y north, metres. Geometry inside the
planner is shapely in that frame.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely import wkt as shapely_wkt
from shapely.geometry import MultiPolygon, Polygon, mapping, shape
from shapely.geometry.base import BaseGeometry
from shapely.validation import explain_validity

from geo import Projector
from protocol.plan import FieldInput


class FieldError(ValueError):
    """A problem with a field, worded for the person who supplied it."""


@dataclass(frozen=True)
class Field:
    """A field in the local frame: its boundary (holes as interiors) and the projector."""

    boundary: Polygon
    projector: Projector
    name: str | None = None

    @property
    def area_m2(self) -> float:
        return float(self.boundary.area)


def _check_lonlat(geom: BaseGeometry, what: str) -> None:
    coords = np.array([c for part in _rings(geom) for c in part.coords])
    if coords.size == 0:
        raise FieldError(f"{what} has no coordinates")
    if not np.all(np.isfinite(coords)):
        raise FieldError(f"{what} has a coordinate that is not a finite number")
    bad = (np.abs(coords[:, 0]) > 180.0) | (np.abs(coords[:, 1]) > 90.0)
    if bad.any():
        lon, lat = coords[np.argmax(bad)][:2]
        raise FieldError(
            f"{what}: coordinate ({lon}, {lat}) is out of range for WGS84 longitude, latitude"
        )


def _rings(geom: BaseGeometry) -> Iterable[Any]:
    polys = geom.geoms if isinstance(geom, MultiPolygon) else [geom]
    for p in polys:
        if isinstance(p, Polygon):
            yield p.exterior
            yield from p.interiors


def _one_polygon(geom: BaseGeometry, what: str) -> Polygon:
    if isinstance(geom, MultiPolygon):
        parts = [g for g in geom.geoms if not g.is_empty]
        if len(parts) != 1:
            raise FieldError(
                f"{what} has {len(parts)} separate parts; plan each part as its own field"
            )
        geom = parts[0]
    if not isinstance(geom, Polygon):
        raise FieldError(f"{what} must be a Polygon or MultiPolygon, not a {geom.geom_type}")
    return geom


def _validate(poly: Polygon, what: str) -> None:
    if not poly.is_valid:
        why = explain_validity(poly)
        if "Self-intersection" in why or "Ring Self-intersection" in why:
            raise FieldError(f"{what} intersects itself ({why})")
        if "Hole lies outside shell" in why:
            raise FieldError(f"{what} has a hole outside its boundary ({why})")
        raise FieldError(f"{what} is not a valid polygon ({why})")


def build_field(
    boundary_wgs84: BaseGeometry,
    *,
    holes_wgs84: Sequence[tuple[str, BaseGeometry]] = (),
    name: str | None = None,
    max_area_m2: float = 1e7,
) -> Field:
    """Validate and project a WGS84 boundary and extra holes (name, polygon)."""
    what = f"field {name!r}" if name else "the field boundary"
    poly = _one_polygon(boundary_wgs84, what)
    _check_lonlat(poly, what)
    ring = np.asarray(poly.exterior.coords)
    if np.linalg.matrix_rank(ring - ring.mean(axis=0), tol=1e-12) < 2:
        raise FieldError(f"{what} has zero area (its corners lie on one line)")
    _validate(poly, what)
    c = poly.centroid
    proj = Projector.for_point(float(c.x), float(c.y))
    local = _one_polygon(proj.to_local(poly), what)
    if local.area < 1.0:
        raise FieldError(f"{what} has zero area ({local.area:.3g} m^2)")
    if local.area > max_area_m2:
        raise FieldError(
            f"{what} is {local.area / 1e4:.1f} ha, over the limit of {max_area_m2 / 1e4:.0f} ha"
        )
    for hole_name, hole in holes_wgs84:
        hw = f"hole {hole_name!r}"
        hp = _one_polygon(hole, hw)
        _check_lonlat(hp, hw)
        _validate(hp, hw)
        hl = proj.to_local(hp)
        if not local.intersects(hl):
            raise FieldError(f"{hw} lies outside the boundary")
        local = _one_polygon(local.difference(hl), f"{what} minus {hw}")
    return Field(boundary=shapely.normalize(local), projector=proj, name=name)


def _geometry_of(obj: dict[str, Any], what: str) -> BaseGeometry:
    try:
        if obj.get("type") == "Feature":
            obj = obj["geometry"]
        return shape(obj)
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise FieldError(f"{what}: not a GeoJSON geometry ({e})") from None


def read_field(
    path: str | Path,
    *,
    feature: str | None = None,
    holes: Sequence[str] = (),
    max_area_m2: float = 1e7,
) -> Field:
    """A field from a GeoJSON (Polygon, MultiPolygon, Feature or FeatureCollection) or WKT file,
    or ISO 11783-10 TaskData (TASKDATA.XML or a zip of it: `planner.taskdata`).

    In a FeatureCollection, `feature` picks the boundary by its `name` property (required when
    there is more than one feature) and each of `holes` names a feature to subtract; in
    TaskData, `feature` picks the partfield by name or id, and its obstacles are the holes.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise FieldError(f"{p}: cannot read ({e.strerror or e})") from None
    from planner.taskdata import is_taskdata, taskdata_field

    if is_taskdata(data):
        if holes:
            raise FieldError(f"{p}: --hole needs GeoJSON; TaskData's obstacles are its holes")
        return taskdata_field(data, source=str(p), feature=feature, max_area_m2=max_area_m2)[0]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise FieldError(f"{p}: neither GeoJSON, WKT nor TaskData (not UTF-8 text)") from None
    stripped = text.lstrip()
    if not stripped.startswith("{"):
        if holes or feature:
            raise FieldError(f"{p}: --feature and --hole need a GeoJSON FeatureCollection")
        try:
            geom = shapely_wkt.loads(stripped)
        except (shapely.errors.GEOSException, ValueError) as e:
            raise FieldError(f"{p}: neither GeoJSON nor valid WKT ({e})") from None
        return build_field(geom, name=p.stem, max_area_m2=max_area_m2)
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as e:
        raise FieldError(
            f"{p}: not valid JSON: line {e.lineno} column {e.colno}: {e.msg}"
        ) from None
    if not isinstance(obj, dict):
        raise FieldError(f"{p}: expected a GeoJSON object")
    if obj.get("type") != "FeatureCollection":
        if holes or feature:
            raise FieldError(f"{p}: --feature and --hole need a GeoJSON FeatureCollection")
        return build_field(_geometry_of(obj, str(p)), name=p.stem, max_area_m2=max_area_m2)
    feats = obj.get("features") or []
    by_name = {str((f.get("properties") or {}).get("name")): f for f in feats}
    if feature is None:
        if len(feats) != 1:
            names = ", ".join(sorted(by_name))
            raise FieldError(
                f"{p}: {len(feats)} features; pick the boundary with --feature NAME ({names})"
            )
        chosen = feats[0]
    elif feature not in by_name:
        raise FieldError(
            f"{p}: no feature named {feature!r} (there are: {', '.join(sorted(by_name))})"
        )
    else:
        chosen = by_name[feature]
    hole_geoms = []
    for h in holes:
        if h not in by_name:
            raise FieldError(f"{p}: no feature named {h!r} to use as a hole")
        hole_geoms.append((h, _geometry_of(by_name[h], f"{p}: feature {h!r}")))
    return build_field(
        _geometry_of(chosen, f"{p}: feature {feature!r}"),
        holes_wgs84=hole_geoms,
        name=feature or p.stem,
        max_area_m2=max_area_m2,
    )


def field_from_input(inp: FieldInput, *, max_area_m2: float = 1e7) -> Field:
    """A field from the API's FieldInput (see protocol.plan)."""

    def geom(obj: dict[str, Any], what: str) -> BaseGeometry:
        return _geometry_of(obj, what)

    if inp.wkt is not None:
        try:
            boundary = shapely_wkt.loads(inp.wkt)
        except (shapely.errors.GEOSException, ValueError) as e:
            raise FieldError(f"wkt: not valid WKT ({e})") from None
    else:
        assert inp.geometry is not None
        boundary = geom(inp.geometry, "geometry")
    extra = [(f"holes[{i}]", geom(h, f"holes[{i}]")) for i, h in enumerate(inp.holes)]
    extra += [
        (f"exclusions[{i}]", geom(h, f"exclusions[{i}]")) for i, h in enumerate(inp.exclusions)
    ]
    if inp.crs == "wgs84":
        return build_field(boundary, holes_wgs84=extra, name=inp.name, max_area_m2=max_area_m2)
    poly = _one_polygon(boundary, "the field boundary")

    def xy(ring: Any) -> list[tuple[float, float]]:
        return [(float(c[0]), float(c[1])) for c in ring.coords]

    fld = local_polygon(xy(poly.exterior), [xy(r) for r in poly.interiors])
    local = fld.boundary
    for what, g in extra:
        hp = _one_polygon(g, what)
        if not local.intersects(hp):
            raise FieldError(f"{what} lies outside the boundary")
        local = _one_polygon(local.difference(hp), f"the field minus {what}")
    if local.area > max_area_m2:
        raise FieldError(
            f"the field is {local.area / 1e4:.1f} ha, over the limit of {max_area_m2 / 1e4:.0f} ha"
        )
    return Field(boundary=shapely.normalize(local), projector=fld.projector, name=inp.name)


def to_geojson_geometry(geom: BaseGeometry, projector: Projector) -> dict[str, Any]:
    """A local-frame geometry as a WGS84 GeoJSON geometry."""
    return dict(mapping(projector.to_wgs84(geom)))


def local_polygon(
    coords: Sequence[tuple[float, float]], holes: Sequence[Sequence[tuple[float, float]]] = ()
) -> Field:
    """A field given directly in a local metric frame (tests, benchmarks): the frame's origin
    is put at an arbitrary but valid WGS84 point (0.5 deg E, 52 deg N)."""
    poly = Polygon(coords, holes)
    _validate(poly, "the field boundary")
    if poly.area < 1.0:
        raise FieldError(f"the field boundary has zero area ({poly.area:.3g} m^2)")
    if not math.isfinite(poly.area):
        raise FieldError("the field boundary has a coordinate that is not finite")
    return Field(
        boundary=shapely.normalize(poly), projector=Projector.for_point(0.5, 52.0), name="local"
    )
