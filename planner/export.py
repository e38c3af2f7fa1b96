"""The planner's GeoJSON contract: a FeatureCollection in WGS84 for display.

Every feature has `properties.kind` in {"boundary", "headland", "cropped_area", "crop_row",
"lane", "turn", "transition", "sample", "waypoint"}; path pieces (lanes, turns, transitions)
carry the `seq` of their leg, samples their `sample_id` and the `seq` of the leg that ends there;
lanes say whether the mission drives them (`driven`: a sampling mission drives only the lanes
that hold samples).
"""

from __future__ import annotations

from typing import Any

from shapely.geometry import LineString, Point, mapping
from shapely.geometry.base import BaseGeometry

from planner.mission import Plan


def plan_geojson(plan: Plan, *, rows: bool = True) -> dict[str, Any]:
    proj = plan.field.projector
    geoms: list[BaseGeometry] = []
    props: list[dict[str, Any]] = []

    def add(geom: BaseGeometry, kind: str, **more: Any) -> None:
        if not geom.is_empty:
            geoms.append(geom)
            props.append({"kind": kind, **more})

    add(plan.field.boundary, "boundary", name=plan.field.name, area_m2=plan.field.area_m2)
    if plan.headland is not None:
        add(plan.headland, "headland")
    add(plan.layout.cropped, "cropped_area", area_m2=plan.mission.stats.cropped_area_m2)
    if rows:
        for r in plan.layout.rows:
            add(r, "crop_row")
    fr = plan.layout.frame
    driven = set(plan.driven)
    for k, lane in enumerate(plan.layout.lanes):
        line = fr.line(lane.across, lane.a0, lane.a1)
        add(line, "lane", lane=lane.index, cell=lane.cell, driven=k in driven)
    for piece in plan.pieces:
        if piece.kind != "lane":
            add(LineString(piece.path), piece.kind, seq=piece.seq)
    for wp in plan.mission.waypoints:
        if wp.kind == "sample":
            add(Point(wp.x, wp.y), "sample", sample_id=wp.id, seq=wp.seq)
        else:
            add(Point(wp.x, wp.y), "waypoint", id=wp.id, seq=wp.seq)
    # one projection of every coordinate at once: per feature, pyproj's call dominated
    wgs84 = proj.to_wgs84_all(geoms)
    feats = [
        {"type": "Feature", "geometry": dict(mapping(g)), "properties": p}
        for g, p in zip(wgs84, props, strict=True)
    ]
    return {
        "type": "FeatureCollection",
        "features": feats,
        "properties": {"mission_id": plan.mission.mission_id},
    }
