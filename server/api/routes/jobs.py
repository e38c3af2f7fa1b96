from __future__ import annotations

from typing import Annotated, Any

from anyio import to_thread
from fastapi import APIRouter, Query, Request, Response
from fastapi.responses import StreamingResponse
from pydantic import TypeAdapter

from server import crud, jobs, weeds
from server.api.deps import (
    CurrentUser,
    Limit,
    Offset,
    SessionDep,
    StateDep,
    as_json,
    plans,
    until_gone,
)
from server.core.db import transaction
from server.schemas import JobCommand, JobCreate, JobPreview, JobPublic, JobStatus, JobUpdate

router = APIRouter(prefix="/jobs", tags=["jobs"])
JOB_LIST = TypeAdapter(list[JobPublic])


@router.post("/preview", response_model=JobPreview)
async def preview_job(
    body: JobCreate, request: Request, s: SessionDep, state: StateDep, _: CurrentUser
) -> Response:
    """The plan `POST /jobs` would make, not stored: for a form that re-plans as it changes.
    Planned by the planning pool (503 with Retry-After when it is full), stopped when the
    client goes away."""
    s.close()  # the request's session was for the login: planning holds no connection
    plan = jobs.preview_job(state.sessions, plans(state), body, photos=state.bridge.photos)
    return Response(await until_gone(request, plan), media_type="application/json")


@router.post("", status_code=201, response_model=JobPublic)
async def create_job(
    body: JobCreate, request: Request, s: SessionDep, state: StateDep, _: CurrentUser
) -> Response:
    """Plan a job at once; the answer carries the plan's statistics."""
    s.close()
    plan = jobs.create_job(state.sessions, plans(state), body, photos=state.bridge.photos)
    return await as_json(await until_gone(request, plan), status_code=201)


@router.get("", response_model=list[JobPublic])
async def list_jobs(
    state: StateDep,
    _: CurrentUser,
    status: JobStatus | None = None,
    offset: Offset = 0,
    limit: Limit = 100,
) -> Response:
    """The jobs, oldest first. Read and rendered in one trip to a thread (a sync route's
    three, its session in and out and the route, add up under load), one of the few of
    `AppState.list_threads`.
    The rows are read again only once something was written (server.changes); the
    vehicles' progress is looked up for each answer."""

    def read() -> bytes:
        key = (status, offset, limit)
        rows = state.job_lists.get(key)
        if rows is None:
            begun = state.job_lists.begin()
            with transaction(state.sessions) as s:
                rows = crud.list_jobs(s, status=status, offset=offset, limit=limit)
            state.job_lists.put(key, begun, rows)
        return JOB_LIST.dump_json(jobs.publish(rows, bridge=state.bridge))

    assert state.list_threads is not None, "made with the app"
    body = await to_thread.run_sync(read, limiter=state.list_threads)
    return Response(body, media_type="application/json")


@router.get("/{job_id}")
def get_job(job_id: str, s: SessionDep, state: StateDep, _: CurrentUser) -> JobPublic:
    return jobs.read_job(s, job_id=job_id, bridge=state.bridge)


@router.patch("/{job_id}")
def rename_job(
    job_id: str, body: JobUpdate, s: SessionDep, state: StateDep, _: CurrentUser
) -> JobPublic:
    return jobs.rename_job(s, job_id=job_id, body=body, bridge=state.bridge)


@router.delete("/{job_id}", status_code=204)
def delete_job(job_id: str, s: SessionDep, state: StateDep, _: CurrentUser) -> Response:
    """Delete a job (409 while it runs or is paused: abort it first), its rehearsal and its
    path saved by the 3D view."""
    jobs.delete_job(s, job_id=job_id)
    if state.rehearsals is not None:
        state.rehearsals.forget(job_id)
    if state.view is not None:
        state.view.forget(job_id)
    return Response(status_code=204)


@router.get("/{job_id}/plan")
def get_plan(job_id: str, s: SessionDep, _: CurrentUser) -> dict[str, Any]:
    """The mission (protocol.mission.Mission) the vehicle is served."""
    return jobs.job_mission(s, job_id=job_id)


@router.get("/{job_id}/plan.geojson")
def get_plan_geojson(job_id: str, s: SessionDep, _: CurrentUser) -> dict[str, Any]:
    """The plan as the planner's GeoJSON FeatureCollection (WGS84)."""
    return jobs.job_plan_geojson(s, job_id=job_id)


@router.post("/{job_id}/commands")
def command_job(
    job_id: str, body: JobCommand, s: SessionDep, state: StateDep, _: CurrentUser
) -> JobPublic:
    return jobs.command_job(s, job_id=job_id, command=body.command, bridge=state.bridge)


CellM = Annotated[float, Query(ge=0.25, le=20.0, description="cell size [m]")]


class GeoJSONResponse(StreamingResponse):
    media_type = "application/geo+json"


GEOJSON: dict[int | str, dict[str, Any]] = {
    200: {"content": {"application/geo+json": {"schema": {"type": "object"}}}}
}


@router.get("/{job_id}/weedmap", response_class=GeoJSONResponse, responses=GEOJSON)
def get_weed_map(
    job_id: str, s: SessionDep, state: StateDep, _: CurrentUser, cell_m: CellM = 1.0
) -> GeoJSONResponse:
    """The weed cover map from the job's photos so far: GeoJSON cells (WGS84) with cover %
    per class and an uncertainty (see server/weedmap.py). Made here (its errors are the
    answer's status); its text is streamed a few thousand cells at a time, after the
    session has ended."""
    got = weeds.job_weed_map(s, state.bridge.photos, job_id=job_id, cell_m=cell_m)
    return GeoJSONResponse(got.geojson())


def _attachment(data: bytes, media_type: str, filename: str) -> Response:
    headers = {"Content-Disposition": f'attachment; filename="{filename}"'}
    return Response(data, media_type=media_type, headers=headers)


@router.get("/{job_id}/weedmap.tif", response_class=Response)
def get_weed_map_tiff(
    job_id: str, s: SessionDep, state: StateDep, _: CurrentUser, cell_m: CellM = 1.0
) -> Response:
    """The map as a GeoTIFF in the field's UTM zone: band 1 cover %, band 2 uncertainty %."""
    data = weeds.weed_map_geotiff(s, state.bridge.photos, job_id=job_id, cell_m=cell_m)
    return _attachment(data, "image/tiff", f"weedmap-{job_id}.tif")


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
    data = weeds.weed_map_isoxml(
        s,
        state.bridge.photos,
        job_id=job_id,
        cell_m=cell_m,
        rate_l_ha=rate_l_ha,
        threshold_pct=threshold_pct,
    )
    return _attachment(data, "application/zip", f"weedmap-{job_id}.isoxml.zip")
