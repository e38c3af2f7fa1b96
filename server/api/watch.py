"""One poll of a job's row for every event stream that follows the job."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Generic, TypeVar

T = TypeVar("T")


@dataclass
class Watched(Generic[T]):
    """The newest read of a row: `row` (None once it is gone) after `reads` reads; `error`
    what the last read raised, if it did."""

    key: str
    row: T | None = None
    reads: int = 0
    error: BaseException | None = None
    followers: int = 0
    task: asyncio.Task[None] | None = field(default=None, repr=False)


class RowWatch(Generic[T]):
    """Reads each followed row every `period_s` (with `read`, on a thread) while anyone
    follows it: 20 streams of 3 jobs cost 3 reads a period, not 20. Used from the event loop
    only."""

    def __init__(self, read: Callable[[str], T | None], *, period_s: float) -> None:
        self._read, self.period_s = read, period_s
        self._watched: dict[str, Watched[T]] = {}

    def join(self, key: str) -> Watched[T]:
        """Follow `key`'s row (its polls start with its first follower); `leave` after."""
        w = self._watched.get(key)
        if w is None:
            w = self._watched[key] = Watched(key)
            w.task = asyncio.create_task(self._poll(w))
        w.followers += 1
        return w

    def leave(self, w: Watched[T]) -> None:
        w.followers -= 1
        if w.followers == 0:  # its polls stop with its last follower
            del self._watched[w.key]
            assert w.task is not None
            w.task.cancel()

    async def _poll(self, w: Watched[T]) -> None:
        while True:
            await asyncio.sleep(self.period_s)
            try:
                w.row, w.error = await asyncio.to_thread(self._read, w.key), None
            except Exception as e:  # the followers raise it: a stream ends as it did before
                w.error = e
            w.reads += 1
