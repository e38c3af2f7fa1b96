"""The Alembic migrations build exactly the schema the models declare (on SQLite and on
PostgreSQL): a model changed without a migration fails here, not on a farmer's upgrade."""

from __future__ import annotations

import json

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext

from server.core.db import make_engine, migrate
from server.models import Base


def test_the_migrations_match_the_models(db_url: str) -> None:
    engine = make_engine(db_url)
    try:
        migrate(engine)
        migrate(engine)  # applying them again changes nothing
        with engine.connect() as conn:
            ctx = MigrationContext.configure(conn, opts={"compare_type": True})
            diff = compare_metadata(ctx, Base.metadata)
        assert diff == [], diff
    finally:
        engine.dispose()


def test_0004_backfills_the_counts_and_downgrades(db_url: str) -> None:
    """A job planned before 0004 gets its counts from its stored mission; 0003 again drops
    them and keeps the job."""
    import sqlalchemy as sa
    from alembic import command
    from alembic.config import Config

    from server.core.db import MIGRATIONS

    engine = make_engine(db_url)
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))

    def to(rev: str, *, up: bool = True) -> None:
        with engine.begin() as conn:
            cfg.attributes["connection"] = conn
            (command.upgrade if up else command.downgrade)(cfg, rev)

    mission = {
        "mission_id": "m" * 16,
        "frame": {"crs": "EPSG:32631", "origin_easting": 1.0, "origin_northing": 2.0},
        "legs": [{"seq": i} for i in range(7)],
        "waypoints": [{"kind": "sample"}, {"kind": "sample"}, {"kind": "turn"}],
        "stats": {"path_length_m": 123.5},
    }
    try:
        to("0003")
        with engine.begin() as conn:
            conn.execute(sa.text(
                "INSERT INTO fields (id, name, boundary, holes, guidance, area_m2, source, "
                "created_at) VALUES ('f1', 'f', '{}', '[]', '[]', 1.0, 'geojson', "
                "CURRENT_TIMESTAMP)"))  # fmt: skip
            for jid, mis in (("j1", mission), ("j2", None)):
                conn.execute(
                    sa.text(
                        "INSERT INTO jobs (id, field_id, name, status, spec, mission, legs_done, "
                        "created_at, updated_at) VALUES (:id, 'f1', 'j', 'planned', '{}', "
                        ":mission, 0, CURRENT_TIMESTAMP, CURRENT_TIMESTAMP)"
                    ).bindparams(sa.bindparam("mission", type_=sa.JSON)),
                    {"id": jid, "mission": mis},
                )
        to("0004")
        cols = "mission_id, frame, legs_total, waypoints_total, samples_total, distance_m"
        with engine.connect() as conn:
            got = {r[0]: r[1:] for r in conn.execute(sa.text(f"SELECT id, {cols} FROM jobs"))}
        mid, frame, legs, wps, samples, dist = got["j1"]
        assert (mid, legs, wps, samples, dist) == ("m" * 16, 7, 3, 2, 123.5)
        assert (frame if isinstance(frame, dict) else json.loads(frame)) == mission["frame"]
        assert got["j2"] == (None, None, 0, 0, 0, None)
        to("0003", up=False)
        with engine.connect() as conn:
            names = {c["name"] for c in sa.inspect(conn).get_columns("jobs")}
            assert "legs_total" not in names and "mission" in names
            assert conn.execute(sa.text("SELECT count(*) FROM jobs")).scalar() == 2
        migrate(engine)  # and up again to the head
    finally:
        engine.dispose()
