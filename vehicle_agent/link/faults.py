"""Injected link faults for tests and `agbot field-sim --faults`: seeded message loss and
link cuts (every message dropped while the agent's clock is inside a cut)."""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass, field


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
