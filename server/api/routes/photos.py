"""A job's photos (from the vehicle, or uploaded by hand for a sample), each photo's bytes and
a thumbnail. The bytes are on disk under their sha256, the metadata in the database."""

from __future__ import annotations

import asyncio
from typing import Annotated, Any

from fastapi import APIRouter, Form, HTTPException, Response, UploadFile

from protocol.checks import Text
from protocol.messages import image_kind
from server import weeds
from server.analysis import TooManyPixelsError
from server.api.deps import CurrentUser, SessionDep, StateDep

router = APIRouter(tags=["photos"])


def _with_urls(m: dict[str, Any]) -> dict[str, Any]:
    sha = m["sha256"]
    return {**m, "url": f"/api/v1/photos/{sha}", "thumbnail_url": f"/api/v1/photos/{sha}/thumbnail"}


@router.get("/jobs/{job_id}/photos")
def job_photos(job_id: str, s: SessionDep, state: StateDep, _: CurrentUser) -> list[dict[str, Any]]:
    """The job's photos: sample, leg, pose, time, size, source, analysis, and URLs."""
    return [_with_urls(m) for m in weeds.job_photos(s, state.bridge.photos, job_id=job_id)]


@router.post("/jobs/{job_id}/photos", status_code=201)
async def upload_photo(
    job_id: str,
    file: UploadFile,
    sample_id: Annotated[Text, Form(min_length=1, max_length=100)],
    s: SessionDep,
    state: StateDep,
    _: CurrentUser,
) -> dict[str, Any]:
    """A photo of one of the job's sample points taken by hand (a JPEG or PNG, photographed
    from above like the vehicle's camera), placed at the sample's planned position. A sample
    that has a photo already keeps it: 409. A photo of more than `max_photo_mpx` million
    pixels is refused (413) from its header, before it is decoded."""
    at = weeds.sample_point(s, job_id=job_id, sample_id=sample_id)  # before reading the file
    data = await file.read(state.settings.max_upload_bytes + 1)
    if len(data) > state.settings.max_upload_bytes:
        raise HTTPException(status_code=413, detail="the file is over the upload limit")
    try:  # decoding takes a while: not on the event loop
        kind = await asyncio.to_thread(
            weeds.check_photo, data, max_pixels=state.settings.max_photo_pixels
        )
    except TooManyPixelsError as e:
        raise HTTPException(status_code=413, detail=f"the file: {e}") from None
    row = weeds.add_photo(s, state.bridge.photos, at=at, data=data, kind=kind)
    return _with_urls(weeds.photo_meta(row))


@router.delete("/jobs/{job_id}/photos/{sha256}", status_code=204)
def delete_photo(
    job_id: str, sha256: str, s: SessionDep, state: StateDep, _: CurrentUser
) -> Response:
    """Remove one of the job's photos (its bytes and its record): the weed map is made from
    the photos left, and the 3D view shows its sample pending again. A vehicle's photo sent
    again later is taken again."""
    sample = weeds.delete_photo(s, state.bridge.photos, job_id=job_id, sha256=sha256)
    if state.view is not None and sample is not None:
        state.view.unphotographed(job_id, sample)
    return Response(status_code=204)


def _media_type(data: bytes) -> str:
    kind = image_kind(data)
    return f"image/{kind}" if kind is not None else "application/octet-stream"


@router.get("/photos/{sha256}", response_class=Response)
def photo(sha256: str, s: SessionDep, state: StateDep, _: CurrentUser) -> Response:
    data = weeds.photo_bytes(s, state.bridge.photos, sha256=sha256)
    return Response(
        data, media_type=_media_type(data), headers={"Cache-Control": "private, max-age=31536000"}
    )


@router.get("/photos/{sha256}/thumbnail", response_class=Response)
def thumbnail(sha256: str, s: SessionDep, state: StateDep, _: CurrentUser) -> Response:
    """A PNG at most 256 px on its longer side."""
    png = weeds.photo_thumbnail(s, state.bridge.photos, sha256=sha256)
    return Response(png, media_type="image/png")
