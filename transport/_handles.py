"""Removable registrations: whatever a caller adds (a callback, a declaration) comes back as
a handle whose `remove()` takes it away again, as viser's handles do, never by assigning an
attribute: several listeners can share an event, and each can leave without knowing the
others. The base and the vehicle both register theirs this way."""

from __future__ import annotations

import itertools
import threading
from collections.abc import Callable, Iterator
from typing import Generic, ParamSpec, Protocol

P = ParamSpec("P")


class Handle(Protocol):
    """What an `add`, `on_*` or `declare_*` call returns."""

    def remove(self) -> None:
        """Take the registration away (again: a no-op)."""


class Removal:
    """A handle that runs `undo` once, on the first `remove()`."""

    def __init__(self, undo: Callable[[], None]) -> None:
        self._undo: Callable[[], None] | None = undo
        self._lock = threading.Lock()

    def remove(self) -> None:
        with self._lock:
            undo, self._undo = self._undo, None
        if undo is not None:
            undo()


class Declarations:
    """The handles a link has given out and not yet seen removed: all removed when it
    closes, and kept alive till then (a dropped handle must not undeclare anything)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._handles: set[Removal] = set()

    def add(self, undo: Callable[[], None]) -> Handle:
        handle: Removal

        def remove() -> None:
            with self._lock:
                self._handles.discard(handle)
            undo()

        handle = Removal(remove)
        with self._lock:
            self._handles.add(handle)
        return handle

    def remove_all(self) -> None:
        with self._lock:
            handles = list(self._handles)
        for h in handles:
            h.remove()


class Callbacks(Generic[P]):
    """Functions called with the same arguments, in the order they were added, each added
    with a handle that removes it (from any thread; a call runs over a snapshot, so one may
    remove itself or add another mid-call). Calling them all stops at one that raises (the
    exception goes to whoever called); a caller that must go on iterates and decides."""

    def __init__(self) -> None:
        self._ids = itertools.count()
        self._lock = threading.Lock()
        # replaced, never changed in place: iterating needs no lock
        self._callbacks: dict[int, Callable[P, None]] = {}

    def add(self, callback: Callable[P, None]) -> Handle:
        with self._lock:
            key = next(self._ids)
            self._callbacks = {**self._callbacks, key: callback}
        return Removal(lambda: self._drop(key))

    def _drop(self, key: int) -> None:
        with self._lock:
            self._callbacks = {k: c for k, c in self._callbacks.items() if k != key}

    def __call__(self, *args: P.args, **kwargs: P.kwargs) -> None:
        for callback in self:
            callback(*args, **kwargs)

    def __iter__(self) -> Iterator[Callable[P, None]]:
        return iter(tuple(self._callbacks.values()))

    def __len__(self) -> int:
        return len(self._callbacks)

    def __contains__(self, callback: object) -> bool:
        return callback in self._callbacks.values()
