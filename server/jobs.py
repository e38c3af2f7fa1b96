"""Jobs: planning a stored field, the status machine, and keeping jobs in step with the
vehicles (the bridge's progress) and their schedules.

    draft -> planned -> scheduled -> running <-> paused -> done | aborted | failed

A job is planned when it is created (a plan that cannot be made is a 422 naming the field
at fault). With `start_at` and a vehicle it is scheduled; `JobSupervisor` starts it when its
time has come and its vehicle is connected and idle. Starting hands the mission to the
vehicle through the bridge; pause, resume and abort go to it as operator commands.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from planner import Field, FieldError, Plan, field_from_input, plan_geojson, plan_mission
from planner.sampling import Prior
from protocol.mission import Mission
from protocol.plan import CropSpec, FieldInput, PlanOptions, SamplingSpec
from server.bridge import Bridge
from server.models import FieldRow, JobRow, aware
from server.schemas import JobCommandName, JobCreate

log = logging.getLogger(__name__)

# command -> (the states it may be given in, the state it leads to)
TRANSITIONS: dict[JobCommandName, tuple[frozenset[str], str]] = {
    "start": (frozenset({"planned", "scheduled"}), "running"),
    "pause": (frozenset({"running"}), "paused"),
    "resume": (frozenset({"paused"}), "running"),
    "abort": (frozenset({"planned", "scheduled", "running", "paused"}), "aborted"),
    # propulsion off at once; the job waits, paused, for the stop to be cleared and a resume
    "emergency_stop": (frozenset({"running", "paused"}), "paused"),
    "clear_emergency_stop": (frozenset({"paused"}), "paused"),
}
FINAL = frozenset({"done", "aborted", "failed"})


def commands_for(status: str) -> list[JobCommandName]:
    """The commands a job in `status` takes (what a UI enables)."""
    return [c for c, (allowed, _) in TRANSITIONS.items() if status in allowed]


class ConflictError(Exception):
    """A command the job's status does not allow (HTTP 409)."""

    def __init__(self, message: str, status: str) -> None:
        super().__init__(message)
        self.status = status


def field_of(row: FieldRow) -> Field:
    """The planner's field of a stored one (stored already validated)."""
    return field_from_input(FieldInput(geometry=row.boundary, holes=row.holes, name=row.name))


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
    sampling = SamplingSpec(
        spacing_m=spec.sampling.spacing_m,
        every_lanes=spec.sampling.every_lanes,
        budget=adaptive.budget if adaptive is not None and prior is not None else None,
    )
    return plan_mission(
        field_of(row),
        crop,
        sampling=sampling,
        options=PlanOptions(speed=spec.speed),
        prior=prior if adaptive is not None else None,
    )


def store_plan(job: JobRow, plan: Plan) -> None:
    """The plan as this job's mission: named by the job, so the same plan run by another
    job is another mission (its own id, progress and photos)."""
    assert job.id, "the job row must be flushed first"
    mission = plan.mission.model_copy(update={"run": job.id}).with_id()
    job.mission = mission.model_dump(mode="json")
    job.stats = mission.stats.model_dump(mode="json")
    job.plan_geojson = plan_geojson(dataclasses.replace(plan, mission=mission))
    job.status = "scheduled" if job.start_at is not None and job.vehicle_id else "planned"


def mission_of(job: JobRow) -> Mission:
    assert job.mission is not None
    return Mission.model_validate(job.mission)


def legs_total(job: JobRow) -> int:
    return len(job.mission["legs"]) if job.mission else 0


def apply_command(s: Session, job: JobRow, command: JobCommandName, bridge: Bridge) -> None:
    """Carry out an operator's command on a job, or raise ConflictError."""
    allowed, to = TRANSITIONS[command]
    if job.status not in allowed:
        raise ConflictError(f"a {job.status} job cannot be given {command!r}", job.status)
    vehicle = job.vehicle_id
    if command == "start":
        if vehicle is None:
            raise ConflictError("the job has no vehicle: set vehicle_id first", job.status)
        busy = s.scalar(
            select(JobRow).where(
                JobRow.vehicle_id == vehicle,
                JobRow.status.in_(("running", "paused")),
                JobRow.id != job.id,
            )
        )
        if busy is not None:
            raise ConflictError(f"vehicle {vehicle} is on job {busy.id}", job.status)
        bridge.assign(vehicle, mission_of(job))
        bridge.command(vehicle, "start")
    elif vehicle is not None and job.status in ("running", "paused"):
        bridge.command(vehicle, command)
    job.status = to


def restore(sessions: sessionmaker[Session], bridge: Bridge) -> list[str]:
    """Hand running and paused jobs' missions to their vehicles again after a (re)start: the
    bridge resumes each from its persisted record. The ids of the jobs restored."""
    out = []
    with sessions() as s, s.begin():
        for job in s.scalars(select(JobRow).where(JobRow.status.in_(("running", "paused")))):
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


def sync_progress(job: JobRow, bridge: Bridge) -> bool:
    """Bring a running or paused job in line with its vehicle's record; True if it changed."""
    mission_id = job.mission.get("mission_id") if job.mission else None
    live = vehicle_progress(job.status, job.vehicle_id, mission_id, bridge)
    if live is None or live == (job.status, job.legs_done):
        return False
    job.status, job.legs_done = live
    return True


@dataclass
class JobSupervisor:
    """A thread that keeps jobs in step with the vehicles and starts scheduled ones."""

    sessions: sessionmaker[Session]
    bridge: Bridge
    period_s: float = 1.0

    def __post_init__(self) -> None:
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="job-supervisor", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(5.0)

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            try:
                self.step(datetime.now(UTC))
            except Exception:  # a bad row must not stop the supervision of the others
                log.exception("job supervision failed; trying again")

    def step(self, now: datetime) -> list[tuple[str, str]]:
        """One round: (job id, what happened) for each job that changed."""
        out: list[tuple[str, str]] = []
        with self.sessions() as s, s.begin():
            for job in s.scalars(select(JobRow).where(JobRow.status.in_(("running", "paused")))):
                if sync_progress(job, self.bridge):
                    out.append((job.id, job.status))
            for job in s.scalars(select(JobRow).where(JobRow.status == "scheduled")):
                start_at = aware(job.start_at) if job.start_at is not None else None
                if start_at is None or start_at > now or job.vehicle_id is None:
                    continue
                if not self.bridge.connected(job.vehicle_id):
                    continue
                try:
                    apply_command(s, job, "start", self.bridge)
                except ConflictError as e:
                    log.info("scheduled job %s waits: %s", job.id, e)
                    continue
                out.append((job.id, "running"))
        return out


def field_error_location(e: FieldError) -> list[str | int]:
    """Where in a field's body a planner error points: the input it names (a hole), else the
    boundary (the planner's input `geometry`)."""
    return ["body", *e.loc] if e.loc else ["body", "boundary"]


def summary(job: JobRow) -> dict[str, Any]:
    return {
        "id": job.id,
        "field_id": job.field_id,
        "vehicle_id": job.vehicle_id,
        "status": job.status,
        "stats": job.stats,
        "start_at": aware(job.start_at) if job.start_at is not None else None,
        "legs_done": job.legs_done,
        "legs_total": legs_total(job),
        "commands": commands_for(job.status),
        "error": job.error,
        "created_at": aware(job.created_at),
        "updated_at": aware(job.updated_at),
    }
