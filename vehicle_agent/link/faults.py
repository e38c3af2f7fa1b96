"""Injected link faults for tests and `agbot field-sim --faults`: seeded message loss."""

from __future__ import annotations

import random
from dataclasses import dataclass, field


@dataclass
class MessageLoss:
    """Drops each message with probability `rate`, independently, from a seeded stream."""

    rate: float
    seed: int = 0
    dropped: int = 0
    passed: int = 0
    _rng: random.Random = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not 0.0 <= self.rate < 1.0:
            raise ValueError(f"drop rate {self.rate} is not in [0, 1)")
        self._rng = random.Random(self.seed)

    def drop(self) -> bool:
        if self._rng.random() < self.rate:
            self.dropped += 1
            return True
        self.passed += 1
        return False
