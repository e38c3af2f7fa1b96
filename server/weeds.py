"""A job's photos and its weed map: photos recorded in the database, analysed once each and
mapped; an earlier job's map as the prior of a later plan.

A photo is analysed by the job supervisor soon after it is recorded (`analyse_new_photos`) and
the analysis kept in its row. A read never writes: one that finds a photo not analysed yet
analyses it for its own answer only.
"""

from __future__ import annotations

import io
import logging
import re
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from sqlalchemy.orm import Session, sessionmaker

from planner import Field
from planner.sampling import Prior
from protocol.messages import image_kind
from protocol.mission import Mission, Waypoint
from protocol.potentials import LinePotential
from server import crud
from server.analysis import (
    MAX_PIXELS,
    WORK_PIXELS,
    TooManyPixelsError,
    analyse,
    decode_image,
)
from server.core.db import transaction
from server.errors import (
    ConflictError,
    InvalidInputError,
    NotFoundError,
    UnsupportedMediaError,
    found,
)
from server.isoxml import prescription
from server.models import PhotoRow, aware
from server.photos import PhotoStore
from server.stored import field_of, mission_of, row_spacing_of
from server.weedmap import TooManyCellsError, WeedMap, geojson_chunks, to_geotiff, weed_map

log = logging.getLogger(__name__)
THUMB_PX = 256
_SHA = re.compile(r"^[0-9a-f]{64}$")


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


def _analysis(
    store: PhotoStore, row: PhotoRow, mission: Mission, *, row_spacing: float
) -> dict[str, Any] | None:
    """The photo's analysis, made now; None (logged) if its bytes do not read or decode."""
    heading = row_heading(mission, row.seq)
    try:
        img = decode_image(store.path(row.sha256).read_bytes(), work_pixels=WORK_PIXELS)
    except (OSError, ValueError) as e:
        log.warning("photo %s cannot be analysed: %s", row.sha256[:12], e)
        return None
    a = analyse(
        img,
        row_spacing=row_spacing if heading is not None else None,
        row_angle=(heading or 0.0) - (row.theta or 0.0),
    )
    return asdict(a)


def photo_analyses(
    s: Session, store: PhotoStore, mission: Mission, *, row_spacing: float
) -> list[dict[str, Any]]:
    """Each recorded photo of the mission that analyses, with its analysis (one not kept yet
    is made for this answer only)."""
    out = []
    for row in crud.photos_of_mission(s, mission_id=mission.mission_id):
        analysis = row.analysis
        if analysis is None:
            analysis = _analysis(store, row, mission, row_spacing=row_spacing)
            if analysis is None:
                continue
        out.append({**photo_meta(row), "analysis": analysis})
    return out


def analyse_new_photos(
    sessions: sessionmaker[Session], store: PhotoStore, *, skip: set[str], limit: int = 8
) -> int:
    """Analyse up to `limit` recorded photos of jobs' missions that have no analysis yet (about
    50 ms each: a supervisor's round stays short) and keep the analyses; a photo that cannot be
    analysed joins `skip` (the caller's, for its life). How many were kept."""
    with sessions() as s:
        pending = crud.unanalysed_photos(s, skip=skip, limit=limit)
    missions: dict[str, Mission] = {}
    kept = 0
    for photo, job in pending:
        mission = missions.setdefault(job.id, mission_of(job))
        analysis = _analysis(store, photo, mission, row_spacing=row_spacing_of(job))
        if analysis is None:
            skip.add(photo.sha256)
            continue
        with transaction(sessions) as s:
            crud.set_photo_analysis(s, sha256=photo.sha256, analysis=analysis)
        kept += 1
    return kept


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


def job_photos(s: Session, store: PhotoStore, *, job_id: str) -> list[dict[str, Any]]:
    """The job's photos with their analyses (none before it is planned)."""
    job = found(crud.get_job(s, job_id=job_id), f"no job {job_id}")
    if job.mission is None:
        return []
    return photo_analyses(s, store, mission_of(job), row_spacing=row_spacing_of(job))


@dataclass(frozen=True)
class SamplePoint:
    """A planned sample point of a job, where a photo taken by hand is placed."""

    job_status: str
    mission: Mission
    point: Waypoint


def sample_point(s: Session, *, job_id: str, sample_id: str) -> SamplePoint:
    job = found(crud.get_job(s, job_id=job_id), f"no job {job_id}")
    if job.mission is None:
        raise ConflictError("the job has no plan yet", job.status)
    mission = mission_of(job)
    point = next((w for w in mission.waypoints if w.id == sample_id and w.kind == "sample"), None)
    if point is None:
        raise InvalidInputError(
            ("body", "sample_id"), f"the plan has no sample point {sample_id!r}", value=sample_id
        )
    return SamplePoint(job.status, mission, point)


def check_photo(data: bytes, *, max_pixels: int) -> str:
    """The photo's kind ("jpeg" or "png") once it decodes within `max_pixels` (checked from
    its header first); UnsupportedMediaError or TooManyPixelsError otherwise. Slow (it decodes):
    off the event loop."""
    kind = image_kind(data)
    if kind is None:
        raise UnsupportedMediaError("the photo is not a JPEG or PNG image")
    try:
        decode_image(data, max_pixels=max_pixels)  # a JPEG's or PNG's first bytes are not one
    except TooManyPixelsError:
        raise
    except ValueError as e:
        raise UnsupportedMediaError(f"the photo does not decode: {e}") from None
    return kind


def add_photo(
    s: Session, store: PhotoStore, *, at: SamplePoint, data: bytes, kind: str | None = None
) -> PhotoRow:
    """A photo of sample point `at` taken by hand (a JPEG or PNG, photographed from above like
    the vehicle's camera, of `kind` as `check_photo` found), stored and recorded; a sample
    that has a photo keeps it."""
    if kind is None:
        kind = check_photo(data, max_pixels=MAX_PIXELS)
    mission, point = at.mission, at.point
    if crud.photo_of_sample(s, mission_id=mission.mission_id, sample_id=point.id) is not None:
        raise ConflictError(f"sample {point.id} has a photo already", at.job_status)
    meta = {
        "mission_id": mission.mission_id,
        "sample_id": point.id,
        "seq": point.seq,
        "x": point.x,
        "y": point.y,
        # taken facing along the lane, as the vehicle's camera is
        "theta": row_heading(mission, point.seq) or 0.0,
        "t": None,
        "bytes": len(data),
        "content_type": f"image/{kind}",
        "vehicle": None,
    }
    # recorded here, in the caller's transaction, not by the store's hook
    sha = store.store(data, meta, notify=False)
    return crud.record_photo(s, meta={**meta, "sha256": sha}, source="upload")


def delete_photo(s: Session, store: PhotoStore, *, job_id: str, sha256: str) -> str | None:
    """Remove a photo of the job (its row, then its bytes and sidecar unless another job's
    row holds the same bytes); the weed map is made from the photos left at its next read.
    The sample it was of (None: not a sample's)."""
    job = found(crud.get_job(s, job_id=job_id), f"no job {job_id}")
    row = crud.get_photo(s, sha256=sha256) if _SHA.match(sha256) else None
    if row is None or job.mission is None or row.mission_id != mission_of(job).mission_id:
        raise NotFoundError(f"job {job_id} has no photo {sha256}")
    sample = row.sample_id
    crud.delete_photo(s, row=row)
    s.flush()
    store.remove(sha256)
    return sample


def photo_bytes(s: Session, store: PhotoStore, *, sha256: str) -> bytes:
    if not _SHA.match(sha256) or crud.get_photo(s, sha256=sha256) is None:
        raise NotFoundError("no such photo")
    try:
        return store.path(sha256).read_bytes()
    except OSError:
        raise NotFoundError("no such photo") from None


def photo_thumbnail(s: Session, store: PhotoStore, *, sha256: str) -> bytes:
    """The photo as a PNG at most THUMB_PX on its longer side."""
    from PIL import Image

    data = photo_bytes(s, store, sha256=sha256)
    try:
        img = Image.open(io.BytesIO(data))
        img.thumbnail((THUMB_PX, THUMB_PX))
        buf = io.BytesIO()
        img.convert("RGB").save(buf, format="PNG")
    except OSError:
        raise UnsupportedMediaError("the stored photo is not an image") from None
    return buf.getvalue()


@dataclass(frozen=True)
class JobWeedMap:
    """A job's weed map on its field, from `samples` photos of `mean_cover_pct` cover."""

    field_name: str
    field: Field
    map: WeedMap
    samples: int
    mean_cover_pct: float

    def geojson(self) -> Iterator[bytes]:
        """`GET /jobs/{id}/weedmap`'s answer: the map's cells in WGS84 as a GeoJSON
        FeatureCollection, its text in chunks of a few thousand cells."""
        extra = {"samples": self.samples, "mean_cover_pct": self.mean_cover_pct}
        return geojson_chunks(self.map, self.field.projector, properties=extra)


CELL_M = ("query", "cell_m")


def job_weed_map(
    s: Session, store: PhotoStore, *, job_id: str, cell_m: float, loc: tuple[str, ...] = CELL_M
) -> JobWeedMap:
    """The weed cover map from the job's photos so far, in cells of `cell_m` [m]; an
    InvalidInputError on `loc` if the field has too many of them."""
    job = found(crud.get_job(s, job_id=job_id), f"no job {job_id}")
    mission = mission_of(job)
    row = crud.get_field(s, field_id=job.field_id)
    assert row is not None  # a job's field cannot be deleted under it
    photos = photo_analyses(s, store, mission, row_spacing=row_spacing_of(job))
    if not photos:
        raise ConflictError("no photos analysed yet", job.status)
    fld = field_of(row)
    pts = np.array([[float(p["x"]), float(p["y"])] for p in photos])
    cover = np.array([float(p["analysis"]["weed_cover_pct"]) for p in photos])
    try:
        m = weed_map(fld.boundary, pts, cover, cell_m=cell_m)
    except TooManyCellsError as e:
        raise InvalidInputError(loc, str(e), value=cell_m) from None
    return JobWeedMap(row.name, fld, m, len(photos), round(float(np.mean(cover)), 3))


def weed_map_geotiff(s: Session, store: PhotoStore, *, job_id: str, cell_m: float) -> bytes:
    """The map as a GeoTIFF in the field's UTM zone: band 1 cover %, band 2 uncertainty %."""
    got = job_weed_map(s, store, job_id=job_id, cell_m=cell_m)
    return to_geotiff(got.map, got.field.projector)


def weed_map_isoxml(
    s: Session,
    store: PhotoStore,
    *,
    job_id: str,
    cell_m: float,
    rate_l_ha: float,
    threshold_pct: float,
) -> bytes:
    """An ISO 11783-10 TaskData zip: a task with a type 2 grid spraying `rate_l_ha` where the
    weed cover is at least `threshold_pct` (see server/isoxml.py)."""
    got = job_weed_map(s, store, job_id=job_id, cell_m=cell_m)
    f = got.field
    data, _summary = prescription(
        got.map,
        f.boundary,
        f.projector,
        name=got.field_name,
        rate_l_ha=rate_l_ha,
        threshold_pct=threshold_pct,
    )
    return data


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


def prior_of_job(s: Session, store: PhotoStore, *, prior_job_id: str, field_id: str) -> Prior:
    """An earlier job's weed map on field `field_id`, as the planner's prior (an
    InvalidInputError on `prior_job_id` otherwise)."""
    loc = ("body", "sampling", "adaptive", "prior_job_id")
    prior_job = crud.get_job(s, job_id=prior_job_id)
    if prior_job is None:
        raise InvalidInputError(loc, f"no job {prior_job_id}")
    if prior_job.field_id != field_id:
        raise InvalidInputError(
            loc, f"job {prior_job_id} mapped another field ({prior_job.field_id})"
        )
    try:
        got = job_weed_map(s, store, job_id=prior_job_id, cell_m=1.0, loc=loc)
    except ConflictError:
        raise InvalidInputError(
            loc, f"job {prior_job_id} has no weed map yet (no photos)"
        ) from None
    return prior_of(got.map)
