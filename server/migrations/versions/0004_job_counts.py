"""Jobs keep their plan's counts and ids in columns (legs, waypoints, samples, distance, the
mission id and frame), so that listing jobs and following one need not load the mission.

Revision ID: 0004
Revises: 0003
Create Date: 2027-01-20
"""

from __future__ import annotations

import json
from typing import Any

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None

COLUMNS = ("mission_id", "frame", "legs_total", "waypoints_total", "samples_total", "distance_m")


def counts(mission: dict[str, Any]) -> dict[str, Any]:
    """The columns' values of a stored mission (as server.jobs.store_plan sets them)."""
    waypoints = mission.get("waypoints") or []
    stats = mission.get("stats") or {}
    return {
        "mission_id": mission.get("mission_id"),
        "frame": mission.get("frame"),
        "legs_total": len(mission.get("legs") or []),
        "waypoints_total": len(waypoints),
        "samples_total": sum(1 for w in waypoints if w.get("kind") == "sample"),
        "distance_m": stats.get("path_length_m"),
    }


def upgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("mission_id", sa.String(64), nullable=True))
        batch.add_column(sa.Column("frame", sa.JSON(), nullable=True))
        for name in ("legs_total", "waypoints_total", "samples_total"):
            batch.add_column(sa.Column(name, sa.Integer(), nullable=False, server_default="0"))
        batch.add_column(sa.Column("distance_m", sa.Float(), nullable=True))
        batch.create_index("ix_jobs_mission_id", ["mission_id"])
    _backfill()


def _backfill() -> None:
    """One planned job at a time: a farm's missions together would not fit in memory."""
    conn = op.get_bind()
    jobs = sa.table(
        "jobs",
        sa.column("id", sa.String),
        sa.column("mission", sa.JSON),
        sa.column("frame", sa.JSON),
        *(sa.column(c) for c in COLUMNS if c != "frame"),
    )
    ids = list(conn.scalars(sa.select(jobs.c.id).where(jobs.c.mission.is_not(None))))
    for job_id in ids:
        mission = conn.scalar(sa.select(jobs.c.mission).where(jobs.c.id == job_id))
        if isinstance(mission, str):  # a driver that hands JSON back as text
            mission = json.loads(mission)
        if mission:
            conn.execute(sa.update(jobs).where(jobs.c.id == job_id).values(**counts(mission)))


def downgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.drop_index("ix_jobs_mission_id")
        for name in reversed(COLUMNS):
            batch.drop_column(name)
