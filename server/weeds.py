"""A job's photos analysed (cached by content) and mapped."""

from __future__ import annotations

import json
import logging
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from protocol.mission import Mission
from protocol.potentials import LinePotential
from server.analysis import analyse, decode_image
from server.bridge import Bridge
from server.jobs import field_of
from server.models import FieldRow
from server.weedmap import WeedMap, to_geojson, weed_map

log = logging.getLogger(__name__)


def _row_heading(mission: Mission, seq: int | None) -> float | None:
    legs = mission.legs
    if seq is not None and 0 <= seq < len(legs):
        pot = legs[seq].potential
        if isinstance(pot, LinePotential):
            return pot.heading
    lane = next((leg.potential for leg in legs if isinstance(leg.potential, LinePotential)), None)
    return lane.heading if lane is not None else None


def photo_analyses(
    bridge: Bridge, mission: Mission, *, row_spacing: float, cache: Path
) -> list[dict[str, Any]]:
    """Each stored photo of the mission with its analysis (made once per photo)."""
    out = []
    cache.mkdir(parents=True, exist_ok=True)
    for meta in bridge.photos.of_mission(mission.mission_id):
        sha = meta["sha256"]
        path = cache / f"{sha}.json"
        try:
            result = json.loads(path.read_text())
        except (OSError, ValueError):
            heading = _row_heading(mission, meta.get("seq"))
            theta = float(meta.get("theta") or 0.0)
            try:
                img = decode_image(bridge.photos.path(sha).read_bytes())
            except ValueError as e:
                log.warning("photo %s cannot be analysed: %s", sha[:12], e)
                continue
            a = analyse(
                img,
                row_spacing=row_spacing if heading is not None else None,
                row_angle=(heading or 0.0) - theta,
            )
            result = asdict(a)
            path.write_text(json.dumps(result))
        out.append({**meta, "analysis": result})
    return out


def job_weed_map(
    field: FieldRow, photos: list[dict[str, Any]], *, cell_m: float
) -> tuple[WeedMap, dict[str, Any]]:
    if not photos:
        raise ValueError("no photos analysed yet")
    fld = field_of(field)
    pts = np.array([[float(p["x"]), float(p["y"])] for p in photos])
    cover = np.array([float(p["analysis"]["weed_cover_pct"]) for p in photos])
    m = weed_map(fld.boundary, pts, cover, cell_m=cell_m)
    gj = to_geojson(m, fld.projector)
    gj["properties"]["samples"] = len(photos)
    gj["properties"]["mean_cover_pct"] = round(float(np.mean(cover)), 3)
    return m, gj
