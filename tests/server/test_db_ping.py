"""/health's DatabasePing: one SELECT 1 a `fresh_s` whatever the polling rate, answers from
the last success within `stale_s` without waiting, and the database's error once it stops
answering."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import create_engine, event
from sqlalchemy.exc import OperationalError

from server.core.db import DatabasePing, make_engine


def test_pings_are_shared_kept_and_fail_when_the_database_does(tmp_path: Path) -> None:
    engine = make_engine(f"sqlite:///{tmp_path / 'a.db'}")
    pings: list[str] = []

    @event.listens_for(engine, "before_cursor_execute")
    def count(_c: Any, _cur: Any, statement: str, *_: Any) -> None:
        if statement == "SELECT 1":
            pings.append(statement)

    async def scenario() -> None:
        ping = DatabasePing(engine, fresh_s=0.1, stale_s=0.4)
        await asyncio.gather(*(ping.check() for _ in range(10)))  # the first: waited for
        assert len(pings) == 1
        for _ in range(10):
            await ping.check()  # fresh: no query
        assert len(pings) == 1
        await asyncio.sleep(0.15)
        await ping.check()  # older than fresh_s: answered now, a ping in the background
        await asyncio.sleep(0.1)
        assert len(pings) == 2
        # the database stops answering: the last success holds for stale_s, then its error
        ping.engine = create_engine(f"sqlite:///{tmp_path / 'no' / 'such' / 'dir.db'}")
        await asyncio.sleep(0.5)
        with pytest.raises(OperationalError):
            await ping.check()

    try:
        asyncio.run(scenario())
    finally:
        engine.dispose()
