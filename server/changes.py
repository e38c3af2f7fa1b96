"""A count of the commits in this process that wrote to the database, through any ORM
session: a read made while the count was n still holds while it is n. `ReadCache` keeps
such reads, each for at most `ttl_s` (what a writer outside this process, or outside the ORM,
changes is seen within that)."""

from __future__ import annotations

import threading
import time
from collections.abc import Hashable
from typing import Generic, TypeVar

from sqlalchemy import event
from sqlalchemy.orm import ORMExecuteState, Session, UOWTransaction

V = TypeVar("V")


class _Commits:
    """How many writing commits there have been (bumped from any thread)."""

    def __init__(self) -> None:
        self.n = 0
        self._lock = threading.Lock()

    def bump(self) -> None:
        with self._lock:
            self.n += 1


_commits = _Commits()


@event.listens_for(Session, "after_flush")
def _flushed(s: Session, _: UOWTransaction) -> None:
    s.info["wrote"] = True


@event.listens_for(Session, "do_orm_execute")
def _executed(state: ORMExecuteState) -> None:
    if not state.is_select:  # an UPDATE or DELETE statement run through the session
        state.session.info["wrote"] = True


@event.listens_for(Session, "after_commit")
def _committed(s: Session) -> None:
    # after the commit: a read that starts from now on sees it
    if s.info.pop("wrote", False):
        _commits.bump()


@event.listens_for(Session, "after_rollback")
def _rolled_back(s: Session) -> None:
    s.info.pop("wrote", None)


class ReadCache(Generic[V]):
    """Reads by key, good while no write has been committed since they began (and for at most
    `ttl_s`); `begin()` before reading, `put(key, begun, value)` after."""

    def __init__(self, *, ttl_s: float = 1.0, max_keys: int = 256) -> None:
        self.ttl_s, self.max_keys = ttl_s, max_keys
        self._reads: dict[Hashable, tuple[int, float, V]] = {}

    def get(self, key: Hashable) -> V | None:
        hit = self._reads.get(key)
        if hit is None or hit[0] != _commits.n or time.monotonic() - hit[1] > self.ttl_s:
            return None
        return hit[2]

    @staticmethod
    def begin() -> tuple[int, float]:
        return _commits.n, time.monotonic()

    def put(self, key: Hashable, begun: tuple[int, float], value: V) -> None:
        if len(self._reads) >= self.max_keys:  # many pages asked: start again
            self._reads.clear()
        self._reads[key] = (*begun, value)
