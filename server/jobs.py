"""Jobs: planning a stored field, the status machine, and a job's progress as its vehicle's
record has it.

    draft -> planned -> scheduled -> running <-> paused -> done | aborted | failed

A job is planned when it is created (a plan that cannot be made is a 422 naming the input at
fault). With `start_at` and a vehicle it is scheduled; `server.supervisor.JobSupervisor` starts
it when its time has come and its vehicle is connected and idle, and keeps the rows of running
jobs in step with their vehicles. Starting hands the mission to the vehicle through the bridge;
pause, resume and abort go to it as operator commands. Reads write nothing: a job read between
two rounds of the supervisor shows the vehicle's progress without storing it.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Collection
from typing import Any, TypeVar

from sqlalchemy.orm import Session, sessionmaker
from starlette.concurrency import run_in_threadpool

from planner import FieldError
from planner.limits import PlanLimits
from protocol.mission import Mission
from server import crud
from server.bridge import Bridge
from server.core.db import transaction
from server.errors import ConflictError, InvalidInputError, found
from server.models import JobRow, aware, new_id
from server.photos import PhotoStore
from server.planning import PlanInput, PlanOutput, make_plan, make_preview
from server.schemas import JobCommandName, JobCreate, JobPublic, JobStatus, JobUpdate
from server.stored import mission_of, planned
from server.weeds import prior_of_job
from server.workers import PlanPool

log = logging.getLogger(__name__)
T = TypeVar("T")

# command -> (the states it may be given in, the state it leads to)
TRANSITIONS: dict[JobCommandName, tuple[frozenset[str], str]] = {
    "start": (frozenset({"planned", "scheduled"}), "running"),
    "pause": (frozenset({"running"}), "paused"),
    # running: after a safety stop the vehicle holds on its own (see RESUMABLE)
    "resume": (frozenset({"paused", "running"}), "running"),
    "abort": (frozenset({"planned", "scheduled", "running", "paused"}), "aborted"),
    # propulsion off at once; the job waits, paused, for the stop to be cleared and a resume
    "emergency_stop": (frozenset({"running", "paused"}), "paused"),
    "clear_emergency_stop": (frozenset({"paused"}), "paused"),
}
FINAL = frozenset({"done", "aborted", "failed"})
# the vehicle's own stops that a resume clears (vehicle_agent.safety); a running job whose
# vehicle holds for one of them takes a resume without a pause first
RESUMABLE = frozenset({"paused", "link_lost", "geofence", "loop_stall"})


def commands_for(status: str, stops: Collection[str] = ()) -> list[JobCommandName]:
    """The commands a job in `status` takes (what a UI enables), its vehicle holding for
    `stops`: resume, while running, only after a stop that a resume clears."""
    out = [c for c, (allowed, _) in TRANSITIONS.items() if status in allowed]
    if status == "running" and not RESUMABLE.intersection(stops):
        out.remove("resume")
    return out


def job_stops(status: str, vehicle: str | None, bridge: Bridge) -> list[str]:
    """Why the job's vehicle holds, from its last heartbeat (only while the job is out)."""
    if status not in ("running", "paused") or vehicle is None:
        return []
    hb = bridge.heartbeats.get(vehicle)
    return list(hb.reasons) if hb is not None else []


def planning_input(
    s: Session,
    body: JobCreate,
    *,
    photos: PhotoStore,
    limits: PlanLimits,
    run: str | None = None,
) -> PlanInput:
    """What the plan of `body` needs from the database (read now, in one short session), or
    an InvalidInputError naming the input at fault."""
    fld = crud.get_field(s, field_id=body.field_id)
    if fld is None:
        raise InvalidInputError(("body", "field_id"), f"no field {body.field_id}")
    if body.vehicle_id is not None and crud.get_vehicle(s, vehicle_id=body.vehicle_id) is None:
        raise InvalidInputError(("body", "vehicle_id"), f"no vehicle {body.vehicle_id}")
    prior = None
    if body.sampling.adaptive is not None:
        prior = prior_of_job(
            s, photos, prior_job_id=body.sampling.adaptive.prior_job_id, field_id=fld.id
        )
    return PlanInput(
        boundary=fld.boundary,
        holes=list(fld.holes),
        field_name=fld.name,
        spec=body,
        prior=prior,
        run=run,
        limits=limits,
    )


def input_error(e: FieldError) -> InvalidInputError:
    """A planner error as the API's 422: one naming an input of the job (a row spacing, a
    headland) points at it, any other at the field."""
    named = bool(e.loc) and str(e.loc[0]) in JobCreate.model_fields
    loc = ("body", *e.loc) if named else ("body", "field_id")
    return InvalidInputError(loc, str(e))


async def make_plan_off_loop(
    sessions: sessionmaker[Session],
    pool: PlanPool,
    body: JobCreate,
    *,
    photos: PhotoStore,
    run: str | None = None,
    task: Callable[[PlanInput], T],
) -> tuple[PlanInput, T]:
    """`task` (make_plan, or make_preview) of `body` done by the planning pool: the database read
    in a short session first, none held while it plans (BusyError when the pool is full)."""

    # the planner's own deadline a little before the pool's kill: its error names the stage
    limits = PlanLimits(time_budget_s=0.9 * pool.budget_s)

    def read() -> PlanInput:
        with sessions() as s:
            return planning_input(s, body, photos=photos, limits=limits, run=run)

    inp = await run_in_threadpool(read)
    try:
        return inp, await pool.run(task, inp)
    except FieldError as e:
        raise input_error(e) from None


async def preview_job(
    sessions: sessionmaker[Session], pool: PlanPool, body: JobCreate, *, photos: PhotoStore
) -> bytes:
    """The plan `create_job` would make, not stored: its JobPreview as JSON, rendered by the
    worker (server.planning.make_preview)."""
    _, answer = await make_plan_off_loop(sessions, pool, body, photos=photos, task=make_preview)
    return answer


async def create_job(
    sessions: sessionmaker[Session], pool: PlanPool, body: JobCreate, *, photos: PhotoStore
) -> JobPublic:
    """A job planned at once (its answer carries the plan's statistics); the row is written
    once the plan is made, in a transaction of its own."""
    job_id = new_id()
    inp, out = await make_plan_off_loop(
        sessions, pool, body, photos=photos, run=job_id, task=make_plan
    )

    def store() -> JobPublic:
        with transaction(sessions) as s:
            return _store_job(s, body, job_id=job_id, field_name=inp.field_name, out=out)

    return await run_in_threadpool(store)


def create_job_here(
    s: Session, body: JobCreate, *, photos: PhotoStore, limits: PlanLimits | None = None
) -> JobPublic:
    """`create_job` planned in this thread, in the caller's session (scripts and tests; the
    API plans in the pool)."""
    job_id = new_id()
    limits = limits or PlanLimits()
    inp = planning_input(s, body, photos=photos, limits=limits, run=job_id)
    try:
        out = make_plan(inp)
    except FieldError as e:
        raise input_error(e) from None
    return _store_job(s, body, job_id=job_id, field_name=inp.field_name, out=out)


def _store_job(
    s: Session, body: JobCreate, *, job_id: str, field_name: str, out: PlanOutput
) -> JobPublic:
    if crud.get_field(s, field_id=body.field_id) is None:  # deleted while it was planned
        raise InvalidInputError(("body", "field_id"), f"no field {body.field_id}")
    number = crud.count_jobs_of_field(s, field_id=body.field_id) + 1
    job = crud.create_job(
        s,
        job_id=job_id,
        name=body.name or f"{field_name} #{number}",
        field_id=body.field_id,
        vehicle_id=body.vehicle_id,
        spec=body.model_dump(mode="json"),
        start_at=body.start_at,
    )
    store_plan(job, out)
    s.flush()
    return public(job)


def store_plan(job: JobRow, out: PlanOutput) -> None:
    """The plan as this job's mission (made for it: `PlanInput.run` is the job's id)."""
    assert out.mission is not None, "a preview's plan is not stored"
    mission = Mission.model_validate(out.mission)
    assert mission.run == job.id, "the mission is named by its job"
    job.mission = out.mission
    job.stats = out.stats
    job.plan_geojson = out.geojson
    set_counts(job, mission)
    job.status = "scheduled" if job.start_at is not None and job.vehicle_id else "planned"


def set_counts(job: JobRow, mission: Mission) -> None:
    """The mission's counts and ids in the job's columns: what listing jobs and following
    one read, without the mission."""
    job.mission_id = mission.mission_id
    job.frame = mission.frame.model_dump(mode="json")
    job.legs_total = len(mission.legs)
    job.waypoints_total = len(mission.waypoints)
    job.samples_total = sum(1 for w in mission.waypoints if w.kind == "sample")
    job.distance_m = mission.stats.path_length_m


def legs_total(job: JobRow) -> int:
    return job.legs_total


def read_jobs(
    s: Session, *, bridge: Bridge, status: JobStatus | None, offset: int, limit: int
) -> list[JobPublic]:
    return publish(crud.list_jobs(s, status=status, offset=offset, limit=limit), bridge=bridge)


def publish(rows: list[JobRow], *, bridge: Bridge) -> list[JobPublic]:
    """The jobs as the API shows them, with their vehicles' progress and stops now."""
    return [public(j, progress=live_progress(j, bridge), bridge=bridge) for j in rows]


def read_job(s: Session, *, job_id: str, bridge: Bridge) -> JobPublic:
    job = found(crud.get_job(s, job_id=job_id), f"no job {job_id}")
    return public(job, progress=live_progress(job, bridge), bridge=bridge)


def job_mission(s: Session, *, job_id: str) -> dict[str, Any]:
    """The mission (protocol.mission.Mission) the vehicle is served, as stored."""
    job = found(crud.get_job(s, job_id=job_id), f"no job {job_id}")
    return planned(job, job.mission)


def job_plan_geojson(s: Session, *, job_id: str) -> dict[str, Any]:
    """The plan as the planner's GeoJSON FeatureCollection (WGS84)."""
    job = found(crud.get_job(s, job_id=job_id), f"no job {job_id}")
    return planned(job, job.plan_geojson)


def rename_job(s: Session, *, job_id: str, body: JobUpdate, bridge: Bridge) -> JobPublic:
    job = found(crud.get_job(s, job_id=job_id), f"no job {job_id}")
    crud.update_job(s, row=job, name=body.name)
    return public(job, progress=live_progress(job, bridge), bridge=bridge)


def delete_job(s: Session, *, job_id: str) -> None:
    """Delete a job, or ConflictError while its vehicle is out on it (abort it first). Its
    photos stay in the store (the same bytes may serve another job)."""
    job = found(crud.get_job(s, job_id=job_id), f"no job {job_id}")
    if job.status in crud.ACTIVE:
        raise ConflictError(
            f"the job is {job.status} on vehicle {job.vehicle_id}: abort it before deleting it",
            job.status,
        )
    crud.delete_job(s, row=job)


def command_job(s: Session, *, job_id: str, command: JobCommandName, bridge: Bridge) -> JobPublic:
    """An operator's command carried out on the job brought up to date first, or
    ConflictError."""
    job = found(crud.get_job(s, job_id=job_id), f"no job {job_id}")
    sync_progress(job, bridge)
    apply_command(s, job, command, bridge)
    s.flush()
    return public(job, bridge=bridge)


def apply_command(s: Session, job: JobRow, command: JobCommandName, bridge: Bridge) -> None:
    """Carry out an operator's command on a job, or raise ConflictError."""
    allowed, to = TRANSITIONS[command]
    if job.status not in allowed:
        raise ConflictError(f"a {job.status} job cannot be given {command!r}", job.status)
    vehicle = job.vehicle_id
    if command == "start":
        if vehicle is None:
            raise ConflictError("the job has no vehicle: set vehicle_id first", job.status)
        if not bridge.connected(vehicle):
            raise ConflictError(
                f"vehicle {vehicle} is not connected: start its agent (agbot agent "
                f"--vehicle {vehicle} ...) and wait until it shows connected",
                job.status,
            )
        busy = crud.active_job_of(s, vehicle_id=vehicle, other_than=job.id)
        if busy is not None:
            raise ConflictError(f"vehicle {vehicle} is on job {busy.id}", job.status)
        bridge.assign(vehicle, mission_of(job))
        bridge.command(vehicle, "start")
    elif command == "resume" and job.status == "running":
        stops = job_stops(job.status, vehicle, bridge)
        if not RESUMABLE.intersection(stops):
            raise ConflictError(
                "the vehicle is not stopped: there is nothing to resume", job.status
            )
        bridge.command(str(vehicle), command)
    elif vehicle is not None and job.status in ("running", "paused"):
        bridge.command(vehicle, command)
    job.status = to


def restore(sessions: sessionmaker[Session], bridge: Bridge) -> list[str]:
    """Hand running and paused jobs' missions to their vehicles again after a (re)start: the
    bridge resumes each from its persisted record. The ids of the jobs restored."""
    out = []
    with sessions() as s, s.begin():
        for job in crud.running_jobs(s):
            if job.vehicle_id is not None and job.mission is not None:
                bridge.assign(job.vehicle_id, mission_of(job))
                sync_progress(job, bridge)
                out.append(job.id)
    return out


def vehicle_progress(
    status: str, vehicle: str | None, mission_id: str | None, bridge: Bridge
) -> tuple[str, int] | None:
    """A running or paused job's status and legs done as its vehicle's record has them; None
    where the record does not speak for the job (another mission, or none)."""
    if status not in ("running", "paused") or vehicle is None or mission_id is None:
        return None
    p = bridge.progress(vehicle)
    if p is None or p.mission.mission_id != mission_id:
        return None
    return ("done" if p.finished else status), p.done + 1


def live_progress(job: JobRow, bridge: Bridge) -> tuple[str, int]:
    """The job's status and legs done: its row's, or its vehicle's record's where that is
    ahead (the row catches up at the supervisor's next round)."""
    live = vehicle_progress(job.status, job.vehicle_id, job.mission_id, bridge)
    return live if live is not None else (job.status, job.legs_done)


def sync_progress(job: JobRow, bridge: Bridge) -> bool:
    """Bring a running or paused job in line with its vehicle's record; True if it changed."""
    live = live_progress(job, bridge)
    if live == (job.status, job.legs_done):
        return False
    job.status, job.legs_done = live
    return True


def field_error_location(e: FieldError) -> list[str | int]:
    """Where in a field's body a planner error points: the input it names (a hole), else the
    boundary (the planner's input `geometry`)."""
    return ["body", *e.loc] if e.loc else ["body", "boundary"]


def public(
    job: JobRow, *, progress: tuple[str, int] | None = None, bridge: Bridge | None = None
) -> JobPublic:
    """The job as the API shows it, with `progress` (status, legs done) for the row's and its
    vehicle's stops from the `bridge`."""
    status, legs_done = progress if progress is not None else (job.status, job.legs_done)
    stops = job_stops(status, job.vehicle_id, bridge) if bridge is not None else []
    return JobPublic.model_validate(
        {
            "id": job.id,
            "name": job.name,
            "field_id": job.field_id,
            "vehicle_id": job.vehicle_id,
            "status": status,
            "stats": job.stats,
            "start_at": aware(job.start_at) if job.start_at is not None else None,
            "legs_done": legs_done,
            "legs_total": legs_total(job),
            "commands": commands_for(status, stops),
            "stops": stops,
            "error": job.error,
            "created_at": aware(job.created_at),
            "updated_at": aware(job.updated_at),
        }
    )
