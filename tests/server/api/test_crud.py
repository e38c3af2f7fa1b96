"""The storage functions the jobs, the supervisor and the photos' analysis query with, on
SQLite and on PostgreSQL: which jobs run, which wait for their time, which vehicle is busy, and
which photos still want an analysis (matched to their job by the mission id in its JSON)."""

from __future__ import annotations

from collections.abc import Collection
from datetime import UTC, datetime

from sqlalchemy.orm import Session, sessionmaker

from server import crud
from server.core.db import transaction
from server.models import JobRow
from tests.helpers.api import rectangle


def _at(day: int) -> datetime:
    return datetime(2027, 4, day, 6, 0, tzinfo=UTC)


def _job(
    s: Session,
    field_id: str,
    status: str,
    *,
    vehicle_id: str | None = None,
    mission_id: str | None = None,
    start_at: datetime | None = None,
    updated_at: datetime | None = None,
) -> JobRow:
    job = crud.create_job(
        s,
        name="job",
        field_id=field_id,
        vehicle_id=vehicle_id,
        spec={"row_spacing": 0.5},
        start_at=start_at,
    )
    job.status = status
    if mission_id is not None:
        job.mission = {"mission_id": mission_id, "legs": []}
        job.mission_id = mission_id  # the column jobs are found by (server.jobs.set_counts)
    if updated_at is not None:
        job.updated_at = updated_at
    s.flush()
    return job


def _field(s: Session) -> str:
    return crud.create_field(s, name="f", boundary=rectangle(), holes=[], area_m2=2400.0).id


def test_running_scheduled_and_busy_jobs(sessions: sessionmaker[Session]) -> None:
    with transaction(sessions) as s:
        fid = _field(s)
        crud.create_vehicle(s, vehicle_id="av01", name="")
        on = _job(s, fid, "running", vehicle_id="av01", updated_at=_at(1)).id
        paused = _job(s, fid, "paused", updated_at=_at(2)).id
        _job(s, fid, "planned")
        _job(s, fid, "done", vehicle_id="av01")
        late = _job(s, fid, "scheduled", vehicle_id="av01", start_at=_at(9)).id
        early = _job(s, fid, "scheduled", start_at=_at(8)).id
    with sessions() as s:
        assert [j.id for j in crud.running_jobs(s)] == [paused, on]  # the last changed first
        assert crud.any_running_job(s)
        assert [j.id for j in crud.scheduled_jobs(s)] == [early, late]
        busy = crud.active_job_of(s, vehicle_id="av01")
        assert busy is not None and busy.id == on
        assert crud.active_job_of(s, vehicle_id="av01", other_than=on) is None
        assert crud.active_job_of(s, vehicle_id="av02") is None
    with transaction(sessions) as s:
        for job in crud.running_jobs(s):
            job.status = "done"
    with sessions() as s:
        assert crud.running_jobs(s) == [] and not crud.any_running_job(s)


def test_photos_wanting_an_analysis_come_with_their_job(sessions: sessionmaker[Session]) -> None:
    with transaction(sessions) as s:
        fid = _field(s)
        job = _job(s, fid, "running", mission_id="m1").id
        other = _job(s, fid, "planned", mission_id="m2").id
        _job(s, fid, "draft")  # no mission: matches no photo
        # photos 0 and 1 of m1, 2 of m2; 3 of a mission no job has, 4 of none
        for i, mission in enumerate(("m1", "m1", "m2", "gone", None)):
            crud.record_photo(
                s, meta={"sha256": f"{i}" * 64, "bytes": 1, "mission_id": mission,
                         "sample_id": f"s{i}"},
            )  # fmt: skip

    def pending(s: Session, skip: Collection[str] = ()) -> set[tuple[str, str]]:
        return {(p.sha256[0], j.id) for p, j in crud.unanalysed_photos(s, skip=skip)}

    with sessions() as s:
        assert pending(s) == {("0", job), ("1", job), ("2", other)}
        assert len(crud.unanalysed_photos(s, limit=2)) == 2
        assert pending(s, skip={"0" * 64, "2" * 64}) == {("1", job)}
        found = crud.photo_of_sample(s, mission_id="m1", sample_id="s1")
        assert found is not None and found.sha256 == "1" * 64
        assert crud.photo_of_sample(s, mission_id="m2", sample_id="s1") is None
    with transaction(sessions) as s:
        crud.set_photo_analysis(s, sha256="0" * 64, analysis={"weed_cover_pct": 1.5})
        # made once: a second analysis of the same bytes is not kept
        crud.set_photo_analysis(s, sha256="0" * 64, analysis={"weed_cover_pct": 9.0})
    with sessions() as s:
        row = crud.get_photo(s, sha256="0" * 64)
        assert row is not None and row.analysis == {"weed_cover_pct": 1.5}
        assert pending(s) == {("1", job), ("2", other)}
