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

import dataclasses
import logging
from collections.abc import Collection
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from planner import FieldError, Plan, plan_geojson, plan_mission
from planner.sampling import Prior
from protocol.plan import CropSpec, PlanOptions, SamplingSpec
from protocol.vehicle import VehicleParams
from server import crud
from server.bridge import Bridge
from server.errors import ConflictError, InvalidInputError, found
from server.models import FieldRow, JobRow, aware
from server.photos import PhotoStore
from server.schemas import JobCommandName, JobCreate, JobPreview, JobPublic, JobStatus, JobUpdate
from server.stored import field_of, mission_of, planned
from server.weeds import prior_of_job

log = logging.getLogger(__name__)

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


def with_energy(stats: dict[str, Any], params: VehicleParams | None = None) -> dict[str, Any]:
    """A plan's statistics with the battery energy it needs (`energy_wh`), that as a share of
    the battery (`battery_pct`) and whether it fits in the usable charge (`battery_ok`), from
    the vehicle parameters' energy figures (protocol.vehicle)."""
    p = params or VehicleParams()
    wh = p.mission_energy_wh(
        float(stats.get("path_length_m") or 0.0), float(stats.get("estimated_time_s") or 0.0)
    )
    return {
        **stats,
        "energy_wh": round(wh, 1),
        "battery_pct": round(100.0 * wh / p.battery_wh, 1),
        "battery_ok": wh <= p.usable_wh,
    }


def plan_job(row: FieldRow, spec: JobCreate, *, prior: Prior | None = None) -> Plan:
    """The plan of `spec` on the field (samples placed by `prior` when the spec asks for
    adaptive sampling); FieldError if it cannot be made."""
    crop = CropSpec(
        row_spacing=spec.row_spacing,
        sowing_direction_deg=spec.sowing_direction_deg,
        ab_line=spec.ab_line,
        headland_m=spec.headland_m,
    )
    adaptive = spec.sampling.adaptive
    across = spec.sampling.across_m
    sampling = SamplingSpec(
        spacing_m=spec.sampling.spacing_m,
        pattern=spec.sampling.pattern,
        budget=adaptive.budget if adaptive is not None and prior is not None else None,
        **(
            {"across_m": across}
            if across is not None
            else {"every_lanes": spec.sampling.every_lanes}
        ),
    )
    return plan_mission(
        field_of(row),
        crop,
        sampling=sampling,
        options=PlanOptions(speed=spec.speed, mode=spec.mode),
        prior=prior if adaptive is not None else None,
    )


def plan(s: Session, body: JobCreate, *, photos: PhotoStore) -> tuple[FieldRow, Plan]:
    """The field and the plan of `body`, or an InvalidInputError naming the input at fault."""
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
    try:
        return fld, plan_job(fld, body, prior=prior)
    except FieldError as e:
        # an error naming an input of the job (a row spacing, a headland) points at it, any
        # other planner error at the field
        named = bool(e.loc) and str(e.loc[0]) in JobCreate.model_fields
        loc = ("body", *e.loc) if named else ("body", "field_id")
        raise InvalidInputError(loc, str(e)) from None


def preview_job(s: Session, body: JobCreate, *, photos: PhotoStore) -> JobPreview:
    """The plan `create_job` would make, not stored."""
    _, made = plan(s, body, photos=photos)
    stats = with_energy(made.mission.stats.model_dump(mode="json"))
    return JobPreview(stats=stats, plan=plan_geojson(made))


def create_job(s: Session, body: JobCreate, *, photos: PhotoStore) -> JobPublic:
    """A job planned at once (its answer carries the plan's statistics)."""
    fld, made = plan(s, body, photos=photos)
    number = len(crud.jobs_of_field(s, field_id=fld.id)) + 1
    job = crud.create_job(
        s,
        name=body.name or f"{fld.name} #{number}",
        field_id=fld.id,
        vehicle_id=body.vehicle_id,
        spec=body.model_dump(mode="json"),
        start_at=body.start_at,
    )
    store_plan(job, made)
    s.flush()
    return public(job)


def store_plan(job: JobRow, plan: Plan) -> None:
    """The plan as this job's mission: named by the job, so the same plan run by another
    job is another mission (its own id, progress and photos)."""
    assert job.id, "the job row must be flushed first"
    mission = plan.mission.model_copy(update={"run": job.id}).with_id()
    job.mission = mission.model_dump(mode="json")
    job.stats = with_energy(mission.stats.model_dump(mode="json"))
    job.plan_geojson = plan_geojson(dataclasses.replace(plan, mission=mission))
    job.status = "scheduled" if job.start_at is not None and job.vehicle_id else "planned"


def legs_total(job: JobRow) -> int:
    return len(job.mission["legs"]) if job.mission else 0


def read_jobs(
    s: Session, *, bridge: Bridge, status: JobStatus | None, offset: int, limit: int
) -> list[JobPublic]:
    jobs = crud.list_jobs(s, status=status, offset=offset, limit=limit)
    return [public(j, progress=live_progress(j, bridge), bridge=bridge) for j in jobs]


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
    mission_id = job.mission.get("mission_id") if job.mission else None
    live = vehicle_progress(job.status, job.vehicle_id, mission_id, bridge)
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
