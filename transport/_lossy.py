"""Injected link faults, for tests and `agbot field-sim --faults`: seeded message loss and
link cuts (every message dropped while the clock is inside a cut), wrapped around any link."""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass, field

from transport._handles import Handle
from transport._link import (
    Congestion,
    Link,
    Priority,
    Publisher,
    Query,
    Reliability,
    Reply,
    Sample,
)


@dataclass
class MessageLoss:
    """Drops each message with probability `rate`, independently, from a seeded stream."""

    rate: float
    seed: int = 0
    cuts: list[tuple[float, float]] = field(default_factory=list)  # [t0, t1) on `clock`
    clock: Callable[[], float] | None = None
    dropped: int = 0
    passed: int = 0
    cut_dropped: int = 0
    _rng: random.Random = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not 0.0 <= self.rate < 1.0:
            raise ValueError(f"drop rate {self.rate} is not in [0, 1)")
        for t0, t1 in self.cuts:
            if not t1 > t0:
                raise ValueError(f"link cut [{t0}, {t1}] ends before it starts")
        if self.cuts and self.clock is None:
            raise ValueError("link cuts need a clock")
        self._rng = random.Random(self.seed)

    def cut(self) -> bool:
        """True while the clock is inside a cut."""
        if not self.cuts or self.clock is None:
            return False
        t = self.clock()
        return any(t0 <= t < t1 for t0, t1 in self.cuts)

    def drop(self) -> bool:
        if self.cut():
            self.cut_dropped += 1
            return True
        if self.rate > 0.0 and self._rng.random() < self.rate:
            self.dropped += 1
            return True
        self.passed += 1
        return False


class _LossyPublisher:
    def __init__(self, inner: Publisher, loss: MessageLoss) -> None:
        self._inner, self._loss = inner, loss
        self.key = inner.key

    def put(self, payload: bytes) -> None:
        if not self._loss.drop():
            self._inner.put(payload)

    def remove(self) -> None:
        self._inner.remove()


class LossyLink:
    """`inner` losing messages as `loss` says, one draw each: a put, a query before it is
    sent (the other side never sees it), a query's answer after the other side has acted on
    it, a received sample, a received query (unanswered). Error replies (a timeout among
    them) and liveliness pass untouched."""

    def __init__(self, inner: Link, loss: MessageLoss) -> None:
        self.inner = inner
        self.loss = loss

    def put(
        self,
        key: str,
        payload: bytes,
        *,
        congestion: Congestion | None = None,
        priority: Priority | None = None,
        express: bool | None = None,
    ) -> None:
        if not self.loss.drop():
            self.inner.put(key, payload, congestion=congestion, priority=priority, express=express)

    def declare_publisher(
        self,
        key: str,
        *,
        congestion: Congestion | None = None,
        priority: Priority | None = None,
        reliability: Reliability | None = None,
        express: bool | None = None,
    ) -> Publisher:
        inner = self.inner.declare_publisher(
            key, congestion=congestion, priority=priority, reliability=reliability, express=express
        )
        return _LossyPublisher(inner, self.loss)

    def query(
        self,
        key: str,
        payload: bytes = b"",
        *,
        timeout_s: float,
        congestion: Congestion | None = None,
        priority: Priority | None = None,
    ) -> list[Reply]:
        if self.loss.drop():
            return []
        replies = self.inner.query(
            key, payload, timeout_s=timeout_s, congestion=congestion, priority=priority
        )
        return [r for r in replies if r.error or not self.loss.drop()]

    def declare_subscriber(self, key_expr: str, callback: Callable[[Sample], None]) -> Handle:
        def on_sample(sample: Sample) -> None:
            if not self.loss.drop():
                callback(sample)

        return self.inner.declare_subscriber(key_expr, on_sample)

    def declare_queryable(self, key_expr: str, callback: Callable[[Query], None]) -> Handle:
        def on_query(query: Query) -> None:
            if not self.loss.drop():
                callback(query)

        return self.inner.declare_queryable(key_expr, on_query)

    def declare_token(self, key: str) -> Handle:
        return self.inner.declare_token(key)

    def live_tokens(self, key_expr: str, *, timeout_s: float) -> list[str]:
        return self.inner.live_tokens(key_expr, timeout_s=timeout_s)

    def close(self) -> None:
        self.inner.close()
