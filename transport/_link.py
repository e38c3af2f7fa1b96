"""The link both ends of the protocol use: Zenoh's publish/subscribe and query/reply, cut down
to what the base station and the vehicle need, so that a transport can be swapped under them
(`ZenohLink`, `LoopbackLink`, `LossyLink` around either).

Keys are Zenoh key expressions (`agbot/farm/av01/telemetry`); a subscriber's or queryable's
may hold `*` (one chunk) and `**` (any number of chunks). Options left None take the
transport's defaults (Zenoh's).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import Protocol

from transport._handles import Handle


class LinkError(Exception):
    """The transport refused or failed: an invalid key, a closed link, a router that cannot be
    reached or refuses the credentials."""


class Congestion(Enum):
    """What a message does when the transmission queue is full."""

    DROP = "drop"
    BLOCK = "block"


class Priority(Enum):
    """Zenoh's priorities, the highest first."""

    REAL_TIME = 1
    INTERACTIVE_HIGH = 2
    INTERACTIVE_LOW = 3
    DATA_HIGH = 4
    DATA = 5
    DATA_LOW = 6
    BACKGROUND = 7


class Reliability(Enum):
    """A publisher's delivery guarantee."""

    BEST_EFFORT = "best_effort"
    RELIABLE = "reliable"


@dataclass(frozen=True, slots=True)
class Sample:
    """A message put on `key`."""

    key: str
    payload: bytes


@dataclass(frozen=True, slots=True)
class Reply:
    """One answer to a query: `payload` from a queryable, on `key`; or, with `error`, an error
    whose payload says why (its `key` is the query's). A query that runs out of time ends
    with the error `b"Timeout"`, as Zenoh's do."""

    key: str
    payload: bytes
    error: bool = False


class Query(Protocol):
    """A query as its queryable sees it. Answer it within the callback: the query ends when
    the callback returns."""

    @property
    def key(self) -> str:
        """The key asked for."""

    @property
    def payload(self) -> bytes:
        """What came with it (b"" for nothing)."""

    def reply(self, payload: bytes, *, key: str | None = None) -> None:
        """Answer on `key` (by default the key asked for; LinkError if it does not match it)."""

    def reply_err(self, payload: bytes) -> None:
        """Answer with an error."""


class Publisher(Protocol):
    """A declared publisher: puts on one key with its options fixed."""

    @property
    def key(self) -> str: ...

    def put(self, payload: bytes) -> None: ...

    def remove(self) -> None:
        """Undeclare it (again: a no-op); a put after it raises LinkError."""


class Link(Protocol):
    """One party's session on a transport. Callbacks run on the transport's threads; one that
    raises is logged and the link goes on. Every declaration returns a handle."""

    def put(
        self,
        key: str,
        payload: bytes,
        *,
        congestion: Congestion | None = None,
        priority: Priority | None = None,
        express: bool | None = None,
    ) -> None:
        """Publish `payload` on `key` to every subscriber whose key expression matches."""

    def declare_publisher(
        self,
        key: str,
        *,
        congestion: Congestion | None = None,
        priority: Priority | None = None,
        reliability: Reliability | None = None,
        express: bool | None = None,
    ) -> Publisher:
        """A publisher for many puts on one key."""

    def query(
        self,
        key: str,
        payload: bytes = b"",
        *,
        timeout_s: float,
        congestion: Congestion | None = None,
        priority: Priority | None = None,
    ) -> list[Reply]:
        """Ask every queryable matching `key`; their replies once all have answered, or what
        came within `timeout_s` (then ending with the `Timeout` error). Errors come first,
        then one reply per key (the last received), as Zenoh consolidates them."""

    def declare_subscriber(self, key_expr: str, callback: Callable[[Sample], None]) -> Handle:
        """Call `callback` with every sample put on a key matching `key_expr`, this link's own
        included, in the order each publisher put them."""

    def declare_queryable(self, key_expr: str, callback: Callable[[Query], None]) -> Handle:
        """Answer the queries on keys matching `key_expr`."""

    def declare_token(self, key: str) -> Handle:
        """A liveliness token: `key` is alive while it is declared and the link is open."""

    def live_tokens(self, key_expr: str, *, timeout_s: float) -> list[str]:
        """The keys of the live tokens matching `key_expr`."""

    def close(self) -> None:
        """Undeclare everything and leave (again: a no-op)."""
