"""An in-process link with Zenoh's semantics, for tests and simulations on one machine.

Several `LoopbackLink`s share one `Loopback` as Zenoh sessions share a router. Each link runs
the callbacks of its own subscribers and queryables on one thread of its own, in the order
the messages came, as a session's receiving thread does; a query waits for its queryables on
theirs, so a slow or silent one costs the asker its timeout, not a deadlock. Nothing is ever
congested in process: every message arrives, whatever its options say.
"""

from __future__ import annotations

import itertools
import logging
import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Generic, TypeVar

from transport._handles import Declarations, Handle
from transport._keyexpr import check, intersects
from transport._link import (
    Congestion,
    LinkError,
    Priority,
    Publisher,
    Query,
    Reliability,
    Reply,
    Sample,
)

log = logging.getLogger(__name__)
T = TypeVar("T")


@dataclass(eq=False)
class _Declaration(Generic[T]):
    link: LoopbackLink
    key_expr: str
    callback: Callable[[T], None]
    alive: bool = True


class Loopback:
    """What the links share: every declaration, matched by key expression."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._subscribers: list[_Declaration[Sample]] = []
        self._queryables: list[_Declaration[Query]] = []
        self._tokens: list[tuple[LoopbackLink, str]] = []

    def _add(self, into: list[_Declaration[T]], decl: _Declaration[T]) -> Callable[[], None]:
        """Declare `decl`; the function that undeclares it."""
        with self._lock:
            into.append(decl)

        def undo() -> None:
            decl.alive = False  # a callback already queued for it is skipped
            with self._lock:
                into.remove(decl)

        return undo

    def _matching(self, of: list[_Declaration[T]], key: str) -> list[_Declaration[T]]:
        with self._lock:
            return [d for d in of if intersects(d.key_expr, key)]


class _Pending:
    """One query's replies, gathered as Zenoh's default consolidation does: errors as they
    come, then one reply per key, the last received, once every queryable has finished."""

    def __init__(self, key: str, waiting: int) -> None:
        self.key = key
        self._done = threading.Condition()
        self._waiting = waiting
        self._ended = False
        self._errors: list[Reply] = []
        self._latest: dict[str, Reply] = {}

    def add(self, reply: Reply) -> None:
        with self._done:
            if self._ended:
                return  # too late: the asker has stopped waiting
            if reply.error:
                self._errors.append(reply)
            else:
                self._latest[reply.key] = reply

    def finish(self) -> None:
        with self._done:
            self._waiting -= 1
            self._done.notify_all()

    def wait(self, timeout_s: float) -> list[Reply]:
        with self._done:
            timed_out = not self._done.wait_for(lambda: self._waiting <= 0, timeout_s)
            self._ended = True
            out = [*self._errors, *self._latest.values()]
        if timed_out:
            out.append(Reply(self.key, b"Timeout", error=True))
        return out


@dataclass
class _Query:
    key: str
    payload: bytes
    _pending: _Pending = field(repr=False)
    _ended: bool = False

    def reply(self, payload: bytes, *, key: str | None = None) -> None:
        key = self.key if key is None else check(key)
        if not intersects(key, self.key):
            raise LinkError(f"Attempted to reply on `{key}`, which does not match `{self.key}`")
        self._answer(Reply(key, bytes(payload)))

    def reply_err(self, payload: bytes) -> None:
        self._answer(Reply(self.key, bytes(payload), error=True))

    def _answer(self, reply: Reply) -> None:
        if self._ended:
            raise LinkError("the query has ended: its callback has returned")
        self._pending.add(reply)

    def end(self) -> None:
        self._ended = True
        self._pending.finish()


class _Publisher:
    def __init__(self, link: LoopbackLink, key: str) -> None:
        self.key = key
        self._link: LoopbackLink | None = link

    def put(self, payload: bytes) -> None:
        if self._link is None:
            raise LinkError("Undeclared publisher")
        self._link.put(self.key, payload)

    def remove(self) -> None:
        self._link = None


class LoopbackLink:
    """One party on a `Loopback`."""

    _names = itertools.count(1)

    def __init__(self, loopback: Loopback) -> None:
        self._loopback = loopback
        self._lock = threading.Lock()
        self._closed = False
        self._declarations = Declarations()
        self._jobs: queue.SimpleQueue[Callable[[], None] | None] = queue.SimpleQueue()
        self._thread = threading.Thread(
            target=self._run, name=f"loopback-{next(self._names)}", daemon=True
        )
        self._thread.start()

    def put(
        self,
        key: str,
        payload: bytes,
        *,
        congestion: Congestion | None = None,
        priority: Priority | None = None,
        express: bool | None = None,
    ) -> None:
        self._check_open()
        sample = Sample(check(key), bytes(payload))
        for d in self._loopback._matching(self._loopback._subscribers, key):
            d.link._post(partial(_call, d, sample))

    def declare_publisher(
        self,
        key: str,
        *,
        congestion: Congestion | None = None,
        priority: Priority | None = None,
        reliability: Reliability | None = None,
        express: bool | None = None,
    ) -> Publisher:
        self._check_open()
        return _Publisher(self, check(key))

    def query(
        self,
        key: str,
        payload: bytes = b"",
        *,
        timeout_s: float,
        congestion: Congestion | None = None,
        priority: Priority | None = None,
    ) -> list[Reply]:
        self._check_open()
        targets = self._loopback._matching(self._loopback._queryables, check(key))
        pending = _Pending(key, len(targets))
        for d in targets:
            d.link._post(partial(_serve, d, _Query(key, bytes(payload), pending)))
        return pending.wait(timeout_s)

    def declare_subscriber(self, key_expr: str, callback: Callable[[Sample], None]) -> Handle:
        self._check_open()
        decl = _Declaration(self, check(key_expr), callback)
        return self._declarations.add(self._loopback._add(self._loopback._subscribers, decl))

    def declare_queryable(self, key_expr: str, callback: Callable[[Query], None]) -> Handle:
        self._check_open()
        decl = _Declaration(self, check(key_expr), callback)
        return self._declarations.add(self._loopback._add(self._loopback._queryables, decl))

    def declare_token(self, key: str) -> Handle:
        self._check_open()
        token = (self, check(key))
        lb = self._loopback
        with lb._lock:
            lb._tokens.append(token)

        def undo() -> None:
            with lb._lock:
                lb._tokens.remove(token)

        return self._declarations.add(undo)

    def live_tokens(self, key_expr: str, *, timeout_s: float) -> list[str]:
        self._check_open()
        check(key_expr)
        with self._loopback._lock:
            return [k for _, k in self._loopback._tokens if intersects(k, key_expr)]

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._declarations.remove_all()
        self._jobs.put(None)  # after the jobs already queued, which now only finish
        if threading.current_thread() is not self._thread:
            self._thread.join(5.0)

    def _check_open(self) -> None:
        if self._closed:
            raise LinkError("session closed")

    def _post(self, job: Callable[[], None]) -> None:
        with self._lock:
            if not self._closed:
                self._jobs.put(job)
                return
        job()  # its declaration is gone: it only ends a query waiting on it

    def _run(self) -> None:
        while (job := self._jobs.get()) is not None:
            job()


def _call(decl: _Declaration[T], arg: T) -> None:
    if not decl.alive:
        return
    try:
        decl.callback(arg)
    except Exception:  # as in a Zenoh callback: logged, the link goes on
        log.exception("a callback on %s failed", decl.key_expr)


def _serve(decl: _Declaration[Query], query: _Query) -> None:
    try:
        _call(decl, query)
    finally:
        query.end()
