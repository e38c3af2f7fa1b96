"""Stored rows as the objects the planner and the protocol work with: what the jobs and the
weed maps both read."""

from __future__ import annotations

from typing import TypeVar

from planner import Field, field_from_input
from protocol.mission import Mission
from protocol.plan import FieldInput
from server.errors import ConflictError
from server.models import FieldRow, JobRow

T = TypeVar("T")


def field_of(row: FieldRow) -> Field:
    """The planner's field of a stored one (stored already validated)."""
    return field_from_input(FieldInput(geometry=row.boundary, holes=row.holes, name=row.name))


def planned(job: JobRow, what: T | None) -> T:
    """`what` of the job's plan (its mission, its GeoJSON), or ConflictError if it has none."""
    if what is None:
        raise ConflictError("not planned", job.status)
    return what


def mission_of(job: JobRow) -> Mission:
    return Mission.model_validate(planned(job, job.mission))


def row_spacing_of(job: JobRow) -> float:
    return float(job.spec["row_spacing"])
