"""The database: SQLAlchemy 2 on SQLite (WAL, foreign keys on) by default, PostgreSQL by URL;
the schema by Alembic migrations (`server/migrations`), applied on start."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.orm import Session, sessionmaker

MIGRATIONS = Path(__file__).resolve().parents[1] / "migrations"


def pool_size_for(threads: int) -> int:
    """Connections enough for every thread that may hold one at once: the routes' thread pool
    (`threads`), the event loop's default executor (the event streams' reads) and the
    supervisor's and the bridge's own threads. Fewer, and a burst of requests waits on the
    pool (30 s, then fails) while holding the threads everyone else needs."""
    default_executor = min(32, (os.cpu_count() or 1) + 4)
    return threads + default_executor + 4


def make_engine(url: str, *, pool_size: int = 5) -> Engine:
    sized: dict[str, Any] = {"pool_size": pool_size, "max_overflow": 10}
    if url.startswith("sqlite"):
        path = url.split("///", 1)[-1]
        memory = not path or path == ":memory:" or "mode=memory" in url
        if not memory:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(
            url, connect_args={"check_same_thread": False}, **({} if memory else sized)
        )

        @event.listens_for(engine, "connect")
        def _pragmas(conn: Any, _: Any) -> None:
            cur = conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")  # readers never wait on the writer
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute("PRAGMA busy_timeout=5000")
            cur.close()

        return engine
    return create_engine(url, pool_pre_ping=True, **sized)


def migrate(engine: Engine) -> None:
    """Bring the schema to the newest migration (a no-op when it is there)."""
    from alembic import command
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    with engine.begin() as conn:
        cfg.attributes["connection"] = conn
        command.upgrade(cfg, "head")


def session_factory(engine: Engine) -> sessionmaker[Session]:
    return sessionmaker(engine, expire_on_commit=False)


@contextmanager
def transaction(factory: sessionmaker[Session]) -> Iterator[Session]:
    with factory() as s, s.begin():
        yield s
