"""Fields in and out: GeoJSON, WKT and ISO 11783-10 TaskData bytes in (`parse_field`), the API's
FieldInput (`field_from_input`), WGS84 GeoJSON geometry out (`to_geojson_geometry`).

Every problem is a FieldError whose `loc` names the argument at fault (("feature",),
("holes", k)) or () for the data itself, so each front end words its own flags.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path, PurePath
from typing import Any

import shapely
from shapely import wkt as shapely_wkt
from shapely.geometry import mapping, shape
from shapely.geometry.base import BaseGeometry

from geo import Projector
from planner.field import Field, FieldError, Hole, Loc, build_field, local_field
from planner.taskdata import is_taskdata, taskdata_field
from protocol.checks import check_json
from protocol.plan import FieldInput


def parse_field(
    data: bytes,
    *,
    source: str,
    feature: str | None = None,
    holes: Sequence[str] = (),
    max_area_m2: float = 1e7,
) -> Field:
    """A field from GeoJSON (Polygon, MultiPolygon, Feature or FeatureCollection) or WKT, in
    WGS84, or ISO 11783-10 TaskData (TASKDATA.XML or a zip of it: `planner.taskdata`).

    `source` names the data in messages, and its stem names the field. In a
    FeatureCollection, `feature` picks the boundary by its `name` property (required when
    there is more than one feature; it then names the field) and each of `holes` names a
    feature to subtract; in TaskData, `feature` picks the partfield by name or id, and its
    obstacles are the holes.
    """
    if is_taskdata(data):
        if holes:
            raise FieldError(
                f"{source}: holes by name need GeoJSON; TaskData's obstacles are its holes",
                loc=("holes",),
            )
        return taskdata_field(data, source=source, feature=feature, max_area_m2=max_area_m2)[0]
    stem = PurePath(source).stem
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise FieldError(f"{source}: neither GeoJSON, WKT nor TaskData (not UTF-8 text)") from None
    stripped = text.lstrip()
    if not stripped.startswith("{"):
        _only_in_a_collection(source, feature, holes)
        try:
            geom = shapely_wkt.loads(stripped)
        except (shapely.errors.GEOSException, ValueError) as e:
            raise FieldError(f"{source}: neither GeoJSON nor valid WKT ({e})") from None
        return build_field(geom, name=stem, max_area_m2=max_area_m2)
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as e:
        raise FieldError(
            f"{source}: not valid JSON: line {e.lineno} column {e.colno}: {e.msg}"
        ) from None
    if not isinstance(obj, dict):
        raise FieldError(f"{source}: expected a GeoJSON object")
    try:
        check_json(obj)  # NaN, 10**400, NUL: what neither the planner nor a database takes
    except ValueError as e:
        raise FieldError(f"{source}: {e}") from None
    if obj.get("type") != "FeatureCollection":
        _only_in_a_collection(source, feature, holes)
        return build_field(geometry_of(obj, source), name=stem, max_area_m2=max_area_m2)
    return _collection_field(
        obj, source=source, feature=feature, holes=holes, name=stem, max_area_m2=max_area_m2
    )


def _collection_field(
    obj: dict[str, Any],
    *,
    source: str,
    feature: str | None,
    holes: Sequence[str],
    name: str,
    max_area_m2: float,
) -> Field:
    """The field of a FeatureCollection: the boundary `feature`, the `holes` cut out."""
    feats = obj.get("features") or []
    if not isinstance(feats, list) or not all(isinstance(f, dict) for f in feats):
        raise FieldError(f"{source}: `features` must be a list of GeoJSON Features")
    by_name = {str((f.get("properties") or {}).get("name")): f for f in feats}
    names = ", ".join(sorted(by_name))
    if feature is None:
        if len(feats) != 1:
            raise FieldError(
                f"{source}: {len(feats)} features; name the one that is the boundary ({names})",
                loc=("feature",),
            )
        chosen = feats[0]
    elif feature not in by_name:
        raise FieldError(
            f"{source}: no feature named {feature!r} (there are: {names})", loc=("feature",)
        )
    else:
        chosen = by_name[feature]
    cut = []
    for k, h in enumerate(holes):
        if h not in by_name:
            raise FieldError(f"{source}: no feature named {h!r} to use as a hole", loc=("holes", k))
        geom = geometry_of(by_name[h], f"{source}: feature {h!r}", loc=("holes", k))
        cut.append(Hole(h, geom, ("holes", k)))
    return build_field(
        geometry_of(chosen, f"{source}: feature {feature!r}"),
        holes=cut,
        name=feature or name,
        max_area_m2=max_area_m2,
    )


def _only_in_a_collection(source: str, feature: str | None, holes: Sequence[str]) -> None:
    if feature or holes:
        raise FieldError(
            f"{source}: picking the boundary or holes by name needs a GeoJSON FeatureCollection",
            loc=("feature",) if feature else ("holes",),
        )


def read_field(
    path: str | Path,
    *,
    feature: str | None = None,
    holes: Sequence[str] = (),
    max_area_m2: float = 1e7,
) -> Field:
    """`parse_field` of a file's bytes."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise FieldError(f"{p}: cannot read ({e.strerror or e})") from None
    return parse_field(data, source=str(p), feature=feature, holes=holes, max_area_m2=max_area_m2)


def geometry_of(obj: dict[str, Any], what: str, *, loc: Loc = ()) -> BaseGeometry:
    """The geometry of a GeoJSON geometry or Feature."""
    try:
        if obj.get("type") == "Feature":
            obj = obj["geometry"]
        return shape(obj)
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise FieldError(f"{what}: not a GeoJSON geometry ({e})", loc=loc) from None


def field_from_input(inp: FieldInput, *, max_area_m2: float = 1e7) -> Field:
    """A field from the API's FieldInput (see protocol.plan); errors at ("holes", i) or
    ("exclusions", i), else ()."""
    if inp.wkt is not None:
        try:
            boundary = shapely_wkt.loads(inp.wkt)
        except (shapely.errors.GEOSException, ValueError) as e:
            raise FieldError(f"wkt: not valid WKT ({e})") from None
    else:
        assert inp.geometry is not None
        boundary = geometry_of(inp.geometry, "geometry")
    cut = [
        Hole(f"{key}[{i}]", geometry_of(h, f"{key}[{i}]", loc=(key, i)), (key, i))
        for key, given in (("holes", inp.holes), ("exclusions", inp.exclusions))
        for i, h in enumerate(given)
    ]
    if inp.crs == "wgs84":
        return build_field(boundary, holes=cut, name=inp.name, max_area_m2=max_area_m2)
    return local_field(boundary, holes=cut, name=inp.name, max_area_m2=max_area_m2)


def to_geojson_geometry(geom: BaseGeometry, projector: Projector) -> dict[str, Any]:
    """A local-frame geometry as a WGS84 GeoJSON geometry."""
    return dict(mapping(projector.to_wgs84(geom)))
