"""On SQLite, the jobs table is rebuilt with its two large columns (the mission and its
GeoJSON, megabytes each on a 10 ha field) last. SQLite keeps a row's columns in one record
in their declared order, its tail in a chain of overflow pages: a column after a large one
is found only by walking that chain, so listing three jobs read their missions' pages
(0.65 ms a listing, 0.02 ms with them last). PostgreSQL stores large values out of line
(TOAST) whatever the order: nothing to do there. The logical schema is unchanged.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-17
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None

LARGE = ("mission", "plan_geojson")


def upgrade() -> None:
    conn = op.get_bind()
    if conn.dialect.name != "sqlite":
        return
    names = [c["name"] for c in sa.inspect(conn).get_columns("jobs")]
    order = tuple(n for n in names if n not in LARGE) + LARGE
    if tuple(names) == order:
        return
    # a copy of the table in the new order (its indexes and foreign keys made again)
    with op.batch_alter_table("jobs", recreate="always", partial_reordering=[order]):
        pass


def downgrade() -> None:
    """Nothing: the order of the columns is no part of the schema."""
