"""A photo is analysed once, by a round of the job supervisor, and the analysis kept in its
row; a read before that analyses it for its own answer and keeps nothing (the same answer as
after the round); a photo that will not analyse is left out and not tried again."""

from __future__ import annotations

from pathlib import Path

from sqlalchemy.orm import Session, sessionmaker

from server import crud, jobs, weeds
from server.core.db import transaction
from server.photos import PhotoStore
from server.schemas import JobCreate
from server.stored import mission_of
from tests.helpers.api import rectangle
from tests.helpers.photos import soil_photo

JOB = {"row_spacing": 0.5, "sowing_direction_deg": 0.0, "headland_m": 4.0,
       "sampling": {"spacing_m": 10.0, "every_lanes": 4}}  # fmt: skip


def test_a_photo_is_analysed_once_and_reads_keep_nothing(
    sessions: sessionmaker[Session], tmp_path: Path
) -> None:
    store = PhotoStore(tmp_path / "photos")
    with transaction(sessions) as s:
        fid = crud.create_field(s, name="f", boundary=rectangle(), holes=[], area_m2=2400.0).id
        job = jobs.create_job_here(
            s, JobCreate.model_validate({**JOB, "field_id": fid}), photos=store
        )
        row = crud.get_job(s, job_id=job.id)
        assert row is not None
        samples = [w.id for w in mission_of(row).waypoints if w.kind == "sample"][:3]
        shas = []
        for k, sample in enumerate(samples):
            at = weeds.sample_point(s, job_id=job.id, sample_id=sample)
            data = soil_photo(green=0.15 * k, seed=k)
            shas.append(weeds.add_photo(s, store, at=at, data=data).sha256)
    gone = shas[2]
    store.path(gone).unlink()  # its bytes lost: it cannot be analysed

    mid = mission_of(row).mission_id

    def kept() -> dict[str, object]:
        with sessions() as s:
            return {p.sha256: p.analysis for p in crud.photos_of_mission(s, mission_id=mid)}

    with sessions() as s:
        read = weeds.job_photos(s, store, job_id=job.id)
    assert {p["sha256"] for p in read} == set(shas[:2])
    assert read[0]["analysis"]["vegetation_pct"] != read[1]["analysis"]["vegetation_pct"]
    # the read made the analyses for itself only
    assert kept() == dict.fromkeys(shas, None)

    unreadable: set[str] = set()
    assert weeds.analyse_new_photos(sessions, store, skip=unreadable) == 2
    assert unreadable == {gone}
    assert weeds.analyse_new_photos(sessions, store, skip=unreadable) == 0  # nothing left to try
    assert {k for k, v in kept().items() if v is not None} == set(shas[:2])
    with sessions() as s:
        assert weeds.job_photos(s, store, job_id=job.id) == read
