from __future__ import annotations

import io
import re
from typing import Any

from fastapi import APIRouter, HTTPException, Response

from protocol.messages import image_kind
from protocol.mission import Mission
from server import crud
from server.api.deps import CurrentUser, SessionDep, StateDep
from server.weeds import photo_analyses

router = APIRouter(tags=["photos"])
_SHA = re.compile(r"^[0-9a-f]{64}$")
THUMB_PX = 256


def _media_type(data: bytes) -> str:
    kind = image_kind(data)
    return f"image/{kind}" if kind is not None else "application/octet-stream"


@router.get("/jobs/{job_id}/photos")
def job_photos(job_id: str, s: SessionDep, state: StateDep, _: CurrentUser) -> list[dict[str, Any]]:
    """The photos the vehicle sent for this job: sample, leg, pose, time, size, and URLs."""
    job = crud.get_job(s, job_id=job_id)
    if job is None:
        raise HTTPException(status_code=404, detail=f"no job {job_id}")
    if job.mission is None:
        return []
    out = []
    analysed = photo_analyses(
        state.bridge,
        Mission.model_validate(job.mission),
        row_spacing=float(job.spec["row_spacing"]),
        cache=state.settings.data_dir / "analysis",
    )
    for m in analysed:
        sha = m["sha256"]
        out.append(
            {
                **m,
                "url": f"/api/v1/photos/{sha}",
                "thumbnail_url": f"/api/v1/photos/{sha}/thumbnail",
            }
        )
    return out


def _read(state: Any, sha256: str) -> bytes:
    if not _SHA.match(sha256):
        raise HTTPException(status_code=404, detail="no such photo")
    try:
        data: bytes = state.bridge.photos.path(sha256).read_bytes()
    except OSError:
        raise HTTPException(status_code=404, detail="no such photo") from None
    return data


@router.get("/photos/{sha256}", response_class=Response)
def photo(sha256: str, state: StateDep, _: CurrentUser) -> Response:
    data = _read(state, sha256)
    return Response(
        data, media_type=_media_type(data), headers={"Cache-Control": "private, max-age=31536000"}
    )


@router.get("/photos/{sha256}/thumbnail", response_class=Response)
def thumbnail(sha256: str, state: StateDep, _: CurrentUser) -> Response:
    """A PNG at most 256 px on its longer side."""
    from PIL import Image

    data = _read(state, sha256)
    try:
        img = Image.open(io.BytesIO(data))
        img.thumbnail((THUMB_PX, THUMB_PX))
        buf = io.BytesIO()
        img.convert("RGB").save(buf, format="PNG")
    except OSError:
        raise HTTPException(status_code=415, detail="the stored photo is not an image") from None
    return Response(buf.getvalue(), media_type="image/png")
