"""Callbacks registered by a method that returns a handle (as viser's are), never by assigning
an attribute: several listeners can share an event, and each can leave without knowing the
others."""

from __future__ import annotations

from collections.abc import Callable
from typing import Generic, ParamSpec

P = ParamSpec("P")


class CallbackHandle:
    """What an `on_*` method returns: `remove()` stops the callback being called."""

    def __init__(self, remove: Callable[[], None]) -> None:
        self._remove: Callable[[], None] | None = remove

    def remove(self) -> None:
        """Unregister the callback (a second call does nothing)."""
        if self._remove is not None:
            self._remove()
            self._remove = None


class Callbacks(Generic[P]):
    """Functions called with the same arguments, in the order they were added. One that raises
    stops the call there (the exception goes to whoever called)."""

    def __init__(self) -> None:
        # a tuple, rebuilt on change: a callback may remove itself (or add one) mid-call
        self._fns: tuple[Callable[P, None], ...] = ()

    def add(self, fn: Callable[P, None]) -> CallbackHandle:
        self._fns = (*self._fns, fn)
        return CallbackHandle(lambda: self._discard(fn))

    def _discard(self, fn: Callable[P, None]) -> None:
        i = next((i for i, f in enumerate(self._fns) if f is fn), None)
        if i is not None:
            self._fns = self._fns[:i] + self._fns[i + 1 :]

    def __call__(self, *args: P.args, **kwargs: P.kwargs) -> None:
        for fn in self._fns:
            fn(*args, **kwargs)

    def __len__(self) -> int:
        return len(self._fns)
