"""The database: SQLAlchemy 2 on SQLite (WAL, foreign keys on) by default, PostgreSQL by URL;
the schema by Alembic migrations (`server/migrations`), applied on start."""

from __future__ import annotations

import asyncio
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from anyio import CapacityLimiter, to_thread
from sqlalchemy import Engine, create_engine, event, text
from sqlalchemy.orm import Session, sessionmaker

MIGRATIONS = Path(__file__).resolve().parents[1] / "migrations"


def pool_size_for(threads: int) -> int:
    """Connections enough for every thread that may hold one at once: the routes' thread pool
    (`threads`), the event loop's default executor (the event streams' reads), and the
    supervisor's, the bridge's and /health's own threads. Fewer, and a burst of requests
    waits on the pool (30 s, then fails) holding the threads everyone else needs."""
    default_executor = min(32, (os.cpu_count() or 1) + 4)
    return threads + default_executor + 6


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


class DatabasePing:
    """Whether the database answers (`SELECT 1`), for /health, on threads of its own (a burst
    of requests holding the routes' threads must not make the server look dead). A request
    is answered from the last ping if it succeeded within `stale_s`, and starts a new one
    (one at a time, in the background) once that is over `fresh_s` old: a monitor polling
    at 20 Hz costs a query every `fresh_s`, and waits on none while the database answers. A
    request waits for a ping only when none succeeded within `stale_s`: the first, and any
    after the database stopped answering (whose error it then gets)."""

    def __init__(
        self, engine: Engine, *, threads: int = 2, fresh_s: float = 0.25, stale_s: float = 1.0
    ) -> None:
        self.engine, self.fresh_s, self.stale_s = engine, fresh_s, stale_s
        self._threads = CapacityLimiter(threads)  # made on the event loop it is used from
        self._ok_at: float | None = None
        self._flight: asyncio.Future[None] | None = None

    async def check(self) -> None:
        """Returns when the database has answered within `stale_s`; raises what it raised."""
        age = time.monotonic() - self._ok_at if self._ok_at is not None else None
        if self._flight is None and (age is None or age >= self.fresh_s):
            self._flight = asyncio.ensure_future(self._ping())
            # a ping no request waits for still has its error retrieved (no warning)
            self._flight.add_done_callback(lambda f: f.cancelled() or f.exception())
        if age is not None and age < self.stale_s:
            return
        assert self._flight is not None
        # shielded: a request that goes away does not cancel the others' ping
        await asyncio.shield(self._flight)

    async def _ping(self) -> None:
        try:
            await to_thread.run_sync(self._select_1, limiter=self._threads)
            self._ok_at = time.monotonic()
        finally:
            self._flight = None

    def _select_1(self) -> None:
        with self.engine.connect() as conn:
            conn.execute(text("SELECT 1"))
