"""Storage functions: one session in, rows out; keyword-only arguments throughout."""

from __future__ import annotations

import secrets
from collections.abc import Collection, Sequence
from datetime import datetime
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session, undefer

from server.core.security import hash_password
from server.models import FieldRow, JobRow, PhotoRow, User, VehicleRow


def create_user(s: Session, *, username: str, password: str, role: str = "farmer") -> User:
    user = User(username=username, hashed_password=hash_password(password), role=role)
    s.add(user)
    s.flush()
    return user


def get_user(s: Session, *, username: str) -> User | None:
    return s.scalar(select(User).where(User.username == username))


def get_user_by_id(s: Session, *, user_id: str) -> User | None:
    return s.get(User, user_id)


def create_field(
    s: Session,
    *,
    name: str,
    boundary: dict[str, Any],
    holes: Sequence[dict[str, Any]],
    area_m2: float,
    guidance: Sequence[Any] = (),
    source: str = "geojson",
) -> FieldRow:
    row = FieldRow(
        name=name,
        boundary=boundary,
        holes=list(holes),
        area_m2=area_m2,
        guidance=list(guidance),
        source=source,
    )
    s.add(row)
    s.flush()
    return row


def list_fields(s: Session, *, offset: int = 0, limit: int = 100) -> list[FieldRow]:
    q = select(FieldRow).order_by(FieldRow.created_at, FieldRow.id).offset(offset).limit(limit)
    return list(s.scalars(q))


def get_field(s: Session, *, field_id: str) -> FieldRow | None:
    return s.get(FieldRow, field_id)


def update_field(
    s: Session,
    *,
    row: FieldRow,
    name: str | None = None,
    boundary: dict[str, Any] | None = None,
    holes: Sequence[dict[str, Any]] | None = None,
    area_m2: float | None = None,
) -> FieldRow:
    """Change what is given; the boundary, holes and area go together."""
    if name is not None:
        row.name = name
    if boundary is not None:
        assert holes is not None and area_m2 is not None
        row.boundary, row.holes, row.area_m2 = boundary, list(holes), area_m2
    s.flush()
    return row


def delete_field(s: Session, *, row: FieldRow) -> None:
    s.delete(row)
    s.flush()


def field_named(s: Session, *, name: str, other_than: str | None = None) -> FieldRow | None:
    """The field called `name` (the base station is one farm's: names are unique in it),
    besides field `other_than`."""
    q = select(FieldRow).where(FieldRow.name == name)
    if other_than is not None:
        q = q.where(FieldRow.id != other_than)
    return s.scalars(q.limit(1)).first()


def field_names(s: Session, *, like: str) -> list[str]:
    """The names of the fields called `like` or starting with it."""
    q = select(FieldRow.name).where(FieldRow.name.startswith(like, autoescape=True))
    return list(s.scalars(q))


def jobs_of_field(s: Session, *, field_id: str) -> list[JobRow]:
    return list(s.scalars(select(JobRow).where(JobRow.field_id == field_id)))


def count_jobs_of_field(s: Session, *, field_id: str) -> int:
    q = select(func.count()).select_from(JobRow).where(JobRow.field_id == field_id)
    return int(s.scalar(q) or 0)


def create_vehicle(s: Session, *, vehicle_id: str, name: str) -> tuple[VehicleRow, str]:
    """The new vehicle and its Zenoh password (returned once, stored hashed)."""
    password = secrets.token_urlsafe(24)
    row = VehicleRow(
        id=vehicle_id,
        name=name or vehicle_id,
        zenoh_user=vehicle_id,
        zenoh_password_hash=hash_password(password),
    )
    s.add(row)
    s.flush()
    return row, password


def new_vehicle_password(s: Session, *, row: VehicleRow) -> str:
    password = secrets.token_urlsafe(24)
    row.zenoh_password_hash = hash_password(password)
    s.flush()
    return password


def list_vehicles(s: Session) -> list[VehicleRow]:
    return list(s.scalars(select(VehicleRow).order_by(VehicleRow.id)))


def get_vehicle(s: Session, *, vehicle_id: str) -> VehicleRow | None:
    return s.get(VehicleRow, vehicle_id)


def create_job(
    s: Session,
    *,
    job_id: str | None = None,
    name: str,
    field_id: str,
    vehicle_id: str | None,
    spec: dict[str, Any],
    start_at: datetime | None,
) -> JobRow:
    row = JobRow(
        **({"id": job_id} if job_id is not None else {}),
        name=name,
        field_id=field_id,
        vehicle_id=vehicle_id,
        spec=spec,
        start_at=start_at,
        status="draft",
    )
    s.add(row)
    s.flush()
    return row


def list_jobs(
    s: Session, *, status: str | None = None, offset: int = 0, limit: int = 100
) -> list[JobRow]:
    q = select(JobRow)
    if status is not None:
        q = q.where(JobRow.status == status)
    return list(s.scalars(q.order_by(JobRow.created_at, JobRow.id).offset(offset).limit(limit)))


def get_job(s: Session, *, job_id: str) -> JobRow | None:
    return s.get(JobRow, job_id)


def update_job(s: Session, *, row: JobRow, name: str) -> JobRow:
    row.name = name
    s.flush()
    return row


def delete_job(s: Session, *, row: JobRow) -> None:
    s.delete(row)
    s.flush()


ACTIVE = ("running", "paused")  # a job its vehicle is on


def running_jobs(s: Session, *, missions: bool = False) -> list[JobRow]:
    """The running and paused jobs, the last changed first; with their `missions` loaded
    (for use after the session) or not (the supervisor's rounds need only the columns)."""
    q = select(JobRow).where(JobRow.status.in_(ACTIVE))
    if missions:
        q = q.options(undefer(JobRow.mission))
    return list(s.scalars(q.order_by(JobRow.updated_at.desc(), JobRow.id)))


def latest_run_job(s: Session) -> JobRow | None:
    """The job a vehicle was last sent on (running, paused or ended), its mission loaded."""
    q = (
        select(JobRow)
        .where(
            JobRow.status.in_((*ACTIVE, "done", "aborted", "failed")),
            JobRow.vehicle_id.is_not(None),
            JobRow.mission_id.is_not(None),
        )
        .options(undefer(JobRow.mission))
    )
    return s.scalar(q.order_by(JobRow.updated_at.desc(), JobRow.id).limit(1))


def any_running_job(s: Session) -> bool:
    q = select(JobRow.id).where(JobRow.status.in_(ACTIVE)).limit(1)
    return s.scalar(q) is not None


def scheduled_jobs(s: Session) -> list[JobRow]:
    q = select(JobRow).where(JobRow.status == "scheduled")
    return list(s.scalars(q.order_by(JobRow.start_at, JobRow.id)))


def active_job_of(s: Session, *, vehicle_id: str, other_than: str | None = None) -> JobRow | None:
    """The job `vehicle_id` is on (running or paused), besides job `other_than`."""
    q = select(JobRow).where(JobRow.vehicle_id == vehicle_id, JobRow.status.in_(ACTIVE))
    if other_than is not None:
        q = q.where(JobRow.id != other_than)
    return s.scalar(q)


def record_photo(s: Session, *, meta: dict[str, Any], source: str = "vehicle") -> PhotoRow:
    """The photo's row from its store metadata (`PhotoStore`); an existing row is kept: the
    same bytes sent again are the same photo."""
    row = s.get(PhotoRow, meta["sha256"])
    if row is not None:
        return row
    row = PhotoRow(
        sha256=meta["sha256"],
        mission_id=meta.get("mission_id"),
        vehicle_id=meta.get("vehicle"),
        sample_id=meta.get("sample_id"),
        seq=meta.get("seq"),
        x=meta.get("x"),
        y=meta.get("y"),
        theta=meta.get("theta"),
        t=meta.get("t"),
        size_bytes=int(meta["bytes"]),
        content_type=str(meta.get("content_type") or "application/octet-stream"),
        source=source,
    )
    s.add(row)
    s.flush()
    return row


def get_photo(s: Session, *, sha256: str) -> PhotoRow | None:
    return s.get(PhotoRow, sha256)


def delete_photo(s: Session, *, row: PhotoRow) -> None:
    s.delete(row)


def photos_of_mission(s: Session, *, mission_id: str) -> list[PhotoRow]:
    q = select(PhotoRow).where(PhotoRow.mission_id == mission_id)
    return list(s.scalars(q.order_by(PhotoRow.seq, PhotoRow.sample_id, PhotoRow.sha256)))


def photo_of_sample(s: Session, *, mission_id: str, sample_id: str) -> PhotoRow | None:
    q = select(PhotoRow).where(PhotoRow.mission_id == mission_id, PhotoRow.sample_id == sample_id)
    return s.scalars(q.limit(1)).first()


def known_photos(s: Session) -> set[str]:
    return set(s.scalars(select(PhotoRow.sha256)))


def unanalysed_photos(
    s: Session, *, skip: Collection[str] = (), limit: int = 100
) -> list[tuple[PhotoRow, JobRow]]:
    """Photos of a job's mission with no analysis yet (but those in `skip`), each with its
    job, the oldest first."""
    of_job = JobRow.mission_id == PhotoRow.mission_id
    q = select(PhotoRow, JobRow).join(JobRow, of_job).where(PhotoRow.analysis.is_(None))
    q = q.options(undefer(JobRow.mission))  # read after the session, to analyse
    if skip:
        q = q.where(PhotoRow.sha256.not_in(skip))
    q = q.order_by(PhotoRow.received_at, PhotoRow.sha256).limit(limit)
    return [(photo, job) for photo, job in s.execute(q)]


def set_photo_analysis(s: Session, *, sha256: str, analysis: dict[str, Any]) -> None:
    """Keep a photo's analysis (made once: its bytes never change)."""
    row = s.get(PhotoRow, sha256)
    if row is not None and row.analysis is None:
        row.analysis = analysis
        s.flush()
