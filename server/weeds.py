"""A job's photos: recorded in the database, analysed (once each) and mapped."""

from __future__ import annotations

import logging
from collections.abc import Iterable
from dataclasses import asdict
from typing import Any

import numpy as np
from sqlalchemy.orm import Session, sessionmaker

from planner.sampling import Prior
from protocol.mission import Mission
from protocol.potentials import LinePotential
from server import crud
from server.analysis import analyse, decode_image
from server.core.db import transaction
from server.jobs import field_of
from server.models import FieldRow, PhotoRow, aware
from server.photos import PhotoStore
from server.weedmap import WeedMap, to_geojson, weed_map

log = logging.getLogger(__name__)


def row_heading(mission: Mission, seq: int | None) -> float | None:
    """The crop rows' heading at leg `seq` (its lane's; else the first lane's) [rad]."""
    legs = mission.legs
    if seq is not None and 0 <= seq < len(legs):
        pot = legs[seq].potential
        if isinstance(pot, LinePotential):
            return pot.heading
    lane = next((leg.potential for leg in legs if isinstance(leg.potential, LinePotential)), None)
    return lane.heading if lane is not None else None


def record_photos(sessions: sessionmaker[Session], metas: Iterable[dict[str, Any]]) -> int:
    """Record stored photos (their `PhotoStore` metadata) in the database; how many."""
    n = 0
    with transaction(sessions) as s:
        for meta in metas:
            crud.record_photo(s, meta=meta)
            n += 1
    return n


def unrecorded_photos(sessions: sessionmaker[Session], store: PhotoStore) -> list[dict[str, Any]]:
    """The photos on disk the database does not know (stored just before a crash)."""
    with sessions() as s:
        known = crud.known_photos(s)
    return [m for m in store.all() if m["sha256"] not in known]


def photo_analyses(
    s: Session, store: PhotoStore, mission: Mission, *, row_spacing: float
) -> list[dict[str, Any]]:
    """Each recorded photo of the mission with its analysis (made once per photo, kept in
    its row: they are stored when the caller's transaction commits)."""
    out = []
    for row in crud.photos_of_mission(s, mission_id=mission.mission_id):
        if row.analysis is None:
            heading = row_heading(mission, row.seq)
            try:
                img = decode_image(store.path(row.sha256).read_bytes())
            except (OSError, ValueError) as e:
                log.warning("photo %s cannot be analysed: %s", row.sha256[:12], e)
                continue
            a = analyse(
                img,
                row_spacing=row_spacing if heading is not None else None,
                row_angle=(heading or 0.0) - (row.theta or 0.0),
            )
            row.analysis = asdict(a)
            s.flush()
        out.append({**photo_meta(row), "analysis": row.analysis})
    return out


def photo_meta(row: PhotoRow) -> dict[str, Any]:
    return {
        "sha256": row.sha256,
        "mission_id": row.mission_id,
        "vehicle": row.vehicle_id,
        "sample_id": row.sample_id,
        "seq": row.seq,
        "x": row.x,
        "y": row.y,
        "theta": row.theta,
        "t": row.t,
        "bytes": row.size_bytes,
        "content_type": row.content_type,
        "source": row.source,
        "received_at": aware(row.received_at).isoformat(),
    }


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


def prior_of(m: WeedMap) -> Prior:
    """A weed map as the planner's prior for adaptive sampling: each cell's centre (the
    field's local frame, as a later job's plan on the same field), its cover and the spread
    of the samples behind it, both over the map's highest cover (weed cover is a few percent:
    as fractions of 100 % the map's contrast would vanish under the planner's distance term,
    which is in [0, 1])."""
    cover = np.asarray(m.cover_pct, dtype=float)
    top = float(cover.max()) if cover.size and cover.max() > 0 else 1.0
    return Prior(
        xy=np.asarray(m.centres, dtype=float),
        density=np.clip(cover / top, 0.0, 1.0),
        uncertainty=np.clip(np.asarray(m.spread_pct, dtype=float) / top, 0.0, 1.0),
    )
