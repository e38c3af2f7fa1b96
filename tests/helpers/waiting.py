"""Waiting for a condition in tests, by polling, with a bound."""

from __future__ import annotations

import time
from collections.abc import Callable


def until(cond: Callable[[], object], timeout: float, *, every_s: float = 0.05) -> bool:
    """Whether `cond()` came true within `timeout` seconds."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(every_s)
    return False
