"""The link over Zenoh: the one place that opens and drives a Zenoh session."""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

import zenoh

from protocol.transport import ZenohEndpoints
from transport._handles import Declarations, Handle, Removal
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

_CONGESTION = {
    Congestion.DROP: zenoh.CongestionControl.DROP,
    Congestion.BLOCK: zenoh.CongestionControl.BLOCK,
}
_PRIORITY = {
    Priority.REAL_TIME: zenoh.Priority.REAL_TIME,
    Priority.INTERACTIVE_HIGH: zenoh.Priority.INTERACTIVE_HIGH,
    Priority.INTERACTIVE_LOW: zenoh.Priority.INTERACTIVE_LOW,
    Priority.DATA_HIGH: zenoh.Priority.DATA_HIGH,
    Priority.DATA: zenoh.Priority.DATA,
    Priority.DATA_LOW: zenoh.Priority.DATA_LOW,
    Priority.BACKGROUND: zenoh.Priority.BACKGROUND,
}
_RELIABILITY = {
    Reliability.BEST_EFFORT: zenoh.Reliability.BEST_EFFORT,
    Reliability.RELIABLE: zenoh.Reliability.RELIABLE,
}


def _options(
    congestion: Congestion | None = None,
    priority: Priority | None = None,
    reliability: Reliability | None = None,
    express: bool | None = None,
) -> dict[str, Any]:
    """Zenoh's keyword arguments for the options given (the others keep Zenoh's defaults)."""
    out: dict[str, Any] = {}
    if congestion is not None:
        out["congestion_control"] = _CONGESTION[congestion]
    if priority is not None:
        out["priority"] = _PRIORITY[priority]
    if reliability is not None:
        out["reliability"] = _RELIABILITY[reliability]
    if express is not None:
        out["express"] = express
    return out


@contextmanager
def _link_errors() -> Iterator[None]:
    """Zenoh's errors as LinkError, which the link's users handle whatever the transport."""
    try:
        yield
    except zenoh.ZError as e:
        raise LinkError(str(e)) from None


def _guarded(callback: Callable[[T], None], what: str) -> Callable[[T], None]:
    """`callback`, logging what it raises (Zenoh would print it and go on)."""

    def call(arg: T) -> None:
        try:
            callback(arg)
        except Exception:
            log.exception("a callback on %s failed", what)

    return call


def _undeclare(entity: Any) -> Callable[[], None]:
    def undo() -> None:
        try:
            entity.undeclare()
        except zenoh.ZError as e:  # its session has closed: nothing is left to undeclare
            log.debug("undeclare: %s", e)

    return undo


class _Query:
    def __init__(self, query: zenoh.Query) -> None:
        self._query = query
        self.key = str(query.key_expr)
        self.payload = query.payload.to_bytes() if query.payload is not None else b""

    def reply(self, payload: bytes, *, key: str | None = None) -> None:
        with _link_errors():
            self._query.reply(self.key if key is None else key, payload)

    def reply_err(self, payload: bytes) -> None:
        with _link_errors():
            self._query.reply_err(payload)


class _Publisher:
    def __init__(self, publisher: zenoh.Publisher, key: str) -> None:
        self.key = key
        self._publisher = publisher
        self._handle = Removal(_undeclare(publisher))

    def put(self, payload: bytes) -> None:
        with _link_errors():
            self._publisher.put(payload)

    def remove(self) -> None:
        self._handle.remove()


class ZenohLink:
    """A Zenoh session opened from `endpoints` (a router, a peer or a client of one)."""

    def __init__(self, endpoints: ZenohEndpoints) -> None:
        """LinkError if it cannot open: as a client, no router answers at the endpoints or
        it refuses the credentials."""
        self.endpoints = endpoints
        cfg = zenoh.Config()
        for key, value in endpoints.config_items():
            cfg.insert_json5(key, value)
        with _link_errors():
            self._session = zenoh.open(cfg)
        self._closed = False
        # Zenoh undeclares a token whose object is dropped: the link holds them
        self._declarations = Declarations()

    def put(
        self,
        key: str,
        payload: bytes,
        *,
        congestion: Congestion | None = None,
        priority: Priority | None = None,
        express: bool | None = None,
    ) -> None:
        with _link_errors():
            self._session.put(key, payload, **_options(congestion, priority, express=express))

    def declare_publisher(
        self,
        key: str,
        *,
        congestion: Congestion | None = None,
        priority: Priority | None = None,
        reliability: Reliability | None = None,
        express: bool | None = None,
    ) -> Publisher:
        options = _options(congestion, priority, reliability, express)
        with _link_errors():
            return _Publisher(self._session.declare_publisher(key, **options), key)

    def query(
        self,
        key: str,
        payload: bytes = b"",
        *,
        timeout_s: float,
        congestion: Congestion | None = None,
        priority: Priority | None = None,
    ) -> list[Reply]:
        options = _options(congestion, priority)
        with _link_errors():
            replies = self._session.get(key, payload=payload, timeout=timeout_s, **options)
            return [
                Reply(str(r.ok.key_expr), r.ok.payload.to_bytes())
                if r.ok is not None
                else Reply(key, r.err.payload.to_bytes() if r.err is not None else b"", error=True)
                for r in replies
            ]

    def declare_subscriber(self, key_expr: str, callback: Callable[[Sample], None]) -> Handle:
        def on_sample(s: zenoh.Sample) -> None:
            callback(Sample(str(s.key_expr), s.payload.to_bytes()))

        return self._declare(self._session.declare_subscriber, key_expr, on_sample)

    def declare_queryable(self, key_expr: str, callback: Callable[[Query], None]) -> Handle:
        def on_query(q: zenoh.Query) -> None:
            with q:  # ends the query when the callback returns, whatever still holds it
                callback(_Query(q))

        return self._declare(self._session.declare_queryable, key_expr, on_query)

    def declare_token(self, key: str) -> Handle:
        with _link_errors():
            token = self._session.liveliness().declare_token(key)
        return self._declarations.add(_undeclare(token))

    def live_tokens(self, key_expr: str, *, timeout_s: float) -> list[str]:
        with _link_errors():
            replies = self._session.liveliness().get(key_expr, timeout=timeout_s)
            # its own tokens come twice (local and through the router): each key once
            return list(dict.fromkeys(str(r.ok.key_expr) for r in replies if r.ok is not None))

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._session.close()  # type: ignore[no-untyped-call]  # untyped in zenoh's stubs
            self._declarations.remove_all()

    def _declare(
        self, declare: Callable[..., Any], key_expr: str, on: Callable[[T], None]
    ) -> Handle:
        with _link_errors():
            entity = declare(key_expr, _guarded(on, key_expr))
        return self._declarations.add(_undeclare(entity))
