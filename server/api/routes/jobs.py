from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Response
from fastapi.exceptions import RequestValidationError

from planner import FieldError, plan_geojson
from planner.sampling import Prior
from protocol.mission import Mission
from server import crud
from server.api.deps import CurrentUser, Limit, Offset, SessionDep, StateDep
from server.isoxml import prescription
from server.jobs import (
    ConflictError,
    apply_command,
    field_of,
    plan_job,
    store_plan,
    summary,
    sync_progress,
)
from server.models import JobRow
from server.schemas import JobCommand, JobCreate, JobPreview, JobPublic, JobStatus
from server.weedmap import to_geotiff
from server.weeds import job_weed_map, photo_analyses, prior_of

router = APIRouter(prefix="/jobs", tags=["jobs"])


def _invalid(loc: tuple[str, ...], msg: str) -> RequestValidationError:
    return RequestValidationError([{"loc": loc, "msg": msg, "type": "value_error"}])


def _job(s: Any, job_id: str) -> JobRow:
    job = crud.get_job(s, job_id=job_id)
    if job is None:
        raise HTTPException(status_code=404, detail=f"no job {job_id}")
    return job


def _plan(s: Any, state: Any, body: JobCreate) -> tuple[Any, Any]:
    """The field and the plan of `body`, or a 422 naming the input at fault."""
    fld = crud.get_field(s, field_id=body.field_id)
    if fld is None:
        raise _invalid(("body", "field_id"), f"no field {body.field_id}")
    if body.vehicle_id is not None and crud.get_vehicle(s, vehicle_id=body.vehicle_id) is None:
        raise _invalid(("body", "vehicle_id"), f"no vehicle {body.vehicle_id}")
    prior = None
    if body.sampling.adaptive is not None:
        prior = _prior(s, state, body.sampling.adaptive.prior_job_id, fld.id)
    try:
        return fld, plan_job(fld, body, prior=prior)
    except FieldError as e:
        # a row spacing points at its input, any other planner error at the field (as before)
        loc = ("body", "row_spacing") if e.loc == ("row_spacing",) else ("body", "field_id")
        raise _invalid(loc, str(e)) from None


@router.post("/preview")
def preview_job(body: JobCreate, s: SessionDep, state: StateDep, _: CurrentUser) -> JobPreview:
    """The plan `POST /jobs` would make, not stored: for a form that re-plans as it changes."""
    _, plan = _plan(s, state, body)
    return JobPreview(stats=plan.mission.stats.model_dump(mode="json"), plan=plan_geojson(plan))


@router.post("", status_code=201)
def create_job(body: JobCreate, s: SessionDep, state: StateDep, _: CurrentUser) -> JobPublic:
    """Plan a job at once; the answer carries the plan's statistics."""
    fld, plan = _plan(s, state, body)
    job = crud.create_job(
        s,
        field_id=fld.id,
        vehicle_id=body.vehicle_id,
        spec=body.model_dump(mode="json"),
        start_at=body.start_at,
    )
    store_plan(job, plan)
    s.flush()
    return JobPublic.model_validate(summary(job))


@router.get("")
def list_jobs(
    s: SessionDep,
    state: StateDep,
    _: CurrentUser,
    status: JobStatus | None = None,
    offset: Offset = 0,
    limit: Limit = 100,
) -> list[JobPublic]:
    jobs = crud.list_jobs(s, status=status, offset=offset, limit=limit)
    for j in jobs:
        sync_progress(j, state.bridge)
    return [JobPublic.model_validate(summary(j)) for j in jobs]


@router.get("/{job_id}")
def get_job(job_id: str, s: SessionDep, state: StateDep, _: CurrentUser) -> JobPublic:
    job = _job(s, job_id)
    sync_progress(job, state.bridge)
    return JobPublic.model_validate(summary(job))


def _planned(job: JobRow, what: dict[str, Any] | None) -> dict[str, Any]:
    if what is None:
        raise HTTPException(status_code=409, detail={"msg": "not planned", "status": job.status})
    return what


@router.get("/{job_id}/plan")
def get_plan(job_id: str, s: SessionDep, _: CurrentUser) -> dict[str, Any]:
    """The mission (protocol.mission.Mission) the vehicle is served."""
    job = _job(s, job_id)
    return _planned(job, job.mission)


@router.get("/{job_id}/plan.geojson")
def get_plan_geojson(job_id: str, s: SessionDep, _: CurrentUser) -> dict[str, Any]:
    """The plan as the planner's GeoJSON FeatureCollection (WGS84)."""
    job = _job(s, job_id)
    return _planned(job, job.plan_geojson)


@router.post("/{job_id}/commands")
def command_job(
    job_id: str, body: JobCommand, s: SessionDep, state: StateDep, _: CurrentUser
) -> JobPublic:
    job = _job(s, job_id)
    sync_progress(job, state.bridge)
    try:
        apply_command(s, job, body.command, state.bridge)
    except ConflictError as e:
        raise HTTPException(status_code=409, detail={"msg": str(e), "status": e.status}) from None
    s.flush()
    return JobPublic.model_validate(summary(job))


def _prior(s: Any, state: Any, prior_job_id: str, field_id: str) -> Prior:
    """An earlier job's weed map on the same field, as the planner's prior (422 on
    `prior_job_id` otherwise)."""
    loc = ("body", "sampling", "adaptive", "prior_job_id")
    prior_job = crud.get_job(s, job_id=prior_job_id)
    if prior_job is None:
        raise _invalid(loc, f"no job {prior_job_id}")
    if prior_job.field_id != field_id:
        raise _invalid(loc, f"job {prior_job_id} mapped another field ({prior_job.field_id})")
    try:
        _, m, _ = _weed_map(s, state, prior_job_id, 1.0)
    except HTTPException:
        raise _invalid(loc, f"job {prior_job_id} has no weed map yet (no photos)") from None
    return prior_of(m)


def _weed_map(s: Any, state: Any, job_id: str, cell_m: float) -> tuple[Any, Any, dict[str, Any]]:
    job = _job(s, job_id)
    mission = _planned(job, job.mission)
    fld = crud.get_field(s, field_id=job.field_id)
    assert fld is not None  # a job's field cannot be deleted under it
    photos = photo_analyses(
        s,
        state.bridge.photos,
        Mission.model_validate(mission),
        row_spacing=float(job.spec["row_spacing"]),
    )
    if not photos:
        raise HTTPException(
            status_code=409, detail={"msg": "no photos analysed yet", "status": job.status}
        )
    m, gj = job_weed_map(fld, photos, cell_m=cell_m)
    return fld, m, gj


CellM = Annotated[float, Query(ge=0.25, le=20.0, description="cell size [m]")]


@router.get("/{job_id}/weedmap")
def get_weed_map(
    job_id: str, s: SessionDep, state: StateDep, _: CurrentUser, cell_m: CellM = 1.0
) -> dict[str, Any]:
    """The weed cover map from the job's photos so far: GeoJSON cells (WGS84) with cover %
    per class and an uncertainty (see server/weedmap.py)."""
    return _weed_map(s, state, job_id, cell_m)[2]


@router.get("/{job_id}/weedmap.tif", response_class=Response)
def get_weed_map_tiff(
    job_id: str, s: SessionDep, state: StateDep, _: CurrentUser, cell_m: CellM = 1.0
) -> Response:
    """The map as a GeoTIFF in the field's UTM zone: band 1 cover %, band 2 uncertainty %."""
    fld, m, _gj = _weed_map(s, state, job_id, cell_m)
    data = to_geotiff(m, field_of(fld).projector)
    return Response(
        data,
        media_type="image/tiff",
        headers={"Content-Disposition": f'attachment; filename="weedmap-{job_id}.tif"'},
    )


@router.get("/{job_id}/weedmap.isoxml.zip", response_class=Response)
def get_weed_map_isoxml(
    job_id: str,
    s: SessionDep,
    state: StateDep,
    _: CurrentUser,
    cell_m: CellM = 1.0,
    rate_l_ha: Annotated[float, Query(gt=0, le=2000)] = 200.0,
    threshold_pct: Annotated[float, Query(ge=0, le=100)] = 1.0,
) -> Response:
    """An ISO 11783-10 TaskData zip: a task with a type 2 grid spraying `rate_l_ha` where the
    weed cover is at least `threshold_pct` (see server/isoxml.py)."""
    fld, m, _gj = _weed_map(s, state, job_id, cell_m)
    f = field_of(fld)
    data, _summary = prescription(
        m, f.boundary, f.projector, name=fld.name, rate_l_ha=rate_l_ha, threshold_pct=threshold_pct
    )
    return Response(
        data,
        media_type="application/zip",
        headers={"Content-Disposition": f'attachment; filename="weedmap-{job_id}.isoxml.zip"'},
    )
