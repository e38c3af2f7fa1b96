"""`POST /jobs/{id}/rehearsal` (202: queued; 503 with Retry-After when as many as allowed are
under way) and `GET /jobs/{id}/rehearsal` (its state, then its summary, the driven path
and the crop damage as GeoJSON); `GET /jobs/{id}/rehearsal.png`, its picture. Progress
also comes on the job's event stream (`rehearsal` events)."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, status
from fastapi.responses import FileResponse, JSONResponse

from server import crud
from server.api.deps import AppState, CurrentUser, SessionDep, StateDep
from server.errors import found
from server.rehearsal import BusyError, RehearsalPublic, RehearsalRequest, Rehearsals
from server.stored import mission_of, row_spacing_of

router = APIRouter(prefix="/jobs", tags=["rehearsals"])


def rehearsals_of(state: AppState) -> Rehearsals:
    """The base station's rehearsals (503 when it was started without a rehearser): asked
    for after the job, so that no job is a 404 either way."""
    if state.rehearsals is None:
        raise HTTPException(
            status_code=status.HTTP_503_SERVICE_UNAVAILABLE,
            detail="this base station has no rehearser (start it with `agbot server`)",
        )
    return state.rehearsals


@router.post("/{job_id}/rehearsal", status_code=202, response_model=RehearsalPublic)
def start_rehearsal(
    job_id: str, s: SessionDep, state: StateDep, _: CurrentUser
) -> RehearsalPublic | JSONResponse:
    job = found(crud.get_job(s, job_id=job_id), f"no job {job_id}")
    mission = mission_of(job)  # 409 when not planned
    rehearsals = rehearsals_of(state)
    fld = crud.get_field(s, field_id=job.field_id)
    holes = list(fld.holes) if fld is not None else []
    request = RehearsalRequest(mission=mission, row_spacing=row_spacing_of(job), holes=holes)
    try:
        return rehearsals.start(job_id, request)
    except BusyError as e:
        return JSONResponse(
            {"detail": str(e)}, status_code=503, headers={"Retry-After": str(e.retry_after_s)}
        )


@router.get("/{job_id}/rehearsal")
def get_rehearsal(job_id: str, s: SessionDep, state: StateDep, _: CurrentUser) -> RehearsalPublic:
    found(crud.get_job(s, job_id=job_id), f"no job {job_id}")
    return rehearsals_of(state).get(job_id)


@router.get("/{job_id}/rehearsal.png", response_class=FileResponse)
def get_rehearsal_png(job_id: str, s: SessionDep, state: StateDep, _: CurrentUser) -> FileResponse:
    found(crud.get_job(s, job_id=job_id), f"no job {job_id}")
    return FileResponse(rehearsals_of(state).png(job_id), media_type="image/png")
