"""A job's photos (from the vehicle, or uploaded by hand for a sample), each photo's bytes and
a thumbnail. The bytes are on disk under their sha256, the metadata in the database."""

from __future__ import annotations

import io
import re
from typing import Annotated, Any

from fastapi import APIRouter, Form, HTTPException, Response, UploadFile
from fastapi.exceptions import RequestValidationError

from protocol.messages import image_kind
from protocol.mission import Mission
from server import crud
from server.analysis import decode_image
from server.api.deps import CurrentUser, SessionDep, StateDep
from server.models import JobRow
from server.weeds import photo_analyses, photo_meta, row_heading

router = APIRouter(tags=["photos"])
_SHA = re.compile(r"^[0-9a-f]{64}$")
THUMB_PX = 256


def _with_urls(m: dict[str, Any]) -> dict[str, Any]:
    sha = m["sha256"]
    return {**m, "url": f"/api/v1/photos/{sha}", "thumbnail_url": f"/api/v1/photos/{sha}/thumbnail"}


def _job(s: Any, job_id: str) -> JobRow:
    job = crud.get_job(s, job_id=job_id)
    if job is None:
        raise HTTPException(status_code=404, detail=f"no job {job_id}")
    return job


@router.get("/jobs/{job_id}/photos")
def job_photos(job_id: str, s: SessionDep, state: StateDep, _: CurrentUser) -> list[dict[str, Any]]:
    """The job's photos: sample, leg, pose, time, size, source, analysis, and URLs."""
    job = _job(s, job_id)
    if job.mission is None:
        return []
    analysed = photo_analyses(
        s,
        state.bridge.photos,
        Mission.model_validate(job.mission),
        row_spacing=float(job.spec["row_spacing"]),
    )
    return [_with_urls(m) for m in analysed]


@router.post("/jobs/{job_id}/photos", status_code=201)
async def upload_photo(
    job_id: str,
    file: UploadFile,
    sample_id: Annotated[str, Form(min_length=1, max_length=100)],
    s: SessionDep,
    state: StateDep,
    _: CurrentUser,
) -> dict[str, Any]:
    """A photo of one of the job's sample points taken by hand (a JPEG or PNG, photographed
    from above like the vehicle's camera), placed at the sample's planned position. A sample
    that has a photo already keeps it: 409."""
    job = _job(s, job_id)
    if job.mission is None:
        raise HTTPException(
            status_code=409, detail={"msg": "the job has no plan yet", "status": job.status}
        )
    mission = Mission.model_validate(job.mission)
    point = next((w for w in mission.waypoints if w.id == sample_id and w.kind == "sample"), None)
    if point is None:
        raise RequestValidationError(
            [
                {
                    "type": "value_error",
                    "loc": ("body", "sample_id"),
                    "msg": f"the plan has no sample point {sample_id!r}",
                    "input": sample_id,
                }
            ]
        )
    data = await file.read(state.settings.max_upload_bytes + 1)
    if len(data) > state.settings.max_upload_bytes:
        raise HTTPException(status_code=413, detail="the file is over the upload limit")
    kind = image_kind(data)
    if kind is None:
        raise HTTPException(status_code=415, detail="the photo is not a JPEG or PNG image")
    try:
        decode_image(data)  # a JPEG's or PNG's first bytes are not a photo yet
    except ValueError as e:
        raise HTTPException(status_code=415, detail=f"the photo does not decode: {e}") from None
    if any(
        p.sample_id == sample_id for p in crud.photos_of_mission(s, mission_id=mission.mission_id)
    ):
        raise HTTPException(
            status_code=409,
            detail={"msg": f"sample {sample_id} has a photo already", "status": job.status},
        )
    meta = {
        "mission_id": mission.mission_id,
        "sample_id": sample_id,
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
    # recorded here, in this request's transaction, not by the store's hook
    sha = state.bridge.photos.store(data, meta, notify=False)
    row = crud.record_photo(s, meta={**meta, "sha256": sha}, source="upload")
    return _with_urls(photo_meta(row))


def _read(s: Any, state: Any, sha256: str) -> bytes:
    if not _SHA.match(sha256) or crud.get_photo(s, sha256=sha256) is None:
        raise HTTPException(status_code=404, detail="no such photo")
    try:
        data: bytes = state.bridge.photos.path(sha256).read_bytes()
    except OSError:
        raise HTTPException(status_code=404, detail="no such photo") from None
    return data


def _media_type(data: bytes) -> str:
    kind = image_kind(data)
    return f"image/{kind}" if kind is not None else "application/octet-stream"


@router.get("/photos/{sha256}", response_class=Response)
def photo(sha256: str, s: SessionDep, state: StateDep, _: CurrentUser) -> Response:
    data = _read(s, state, sha256)
    return Response(
        data, media_type=_media_type(data), headers={"Cache-Control": "private, max-age=31536000"}
    )


@router.get("/photos/{sha256}/thumbnail", response_class=Response)
def thumbnail(sha256: str, s: SessionDep, state: StateDep, _: CurrentUser) -> Response:
    """A PNG at most 256 px on its longer side."""
    from PIL import Image

    data = _read(s, state, sha256)
    try:
        img = Image.open(io.BytesIO(data))
        img.thumbnail((THUMB_PX, THUMB_PX))
        buf = io.BytesIO()
        img.convert("RGB").save(buf, format="PNG")
    except OSError:
        raise HTTPException(status_code=415, detail="the stored photo is not an image") from None
    return Response(buf.getvalue(), media_type="image/png")
