"""Callbacks registered by method, each with a handle that removes it."""

from __future__ import annotations

import pytest

from transport import Callbacks


def test_callbacks_run_in_the_order_added_and_a_removed_one_no_more() -> None:
    calls: list[tuple[str, float]] = []
    cbs = Callbacks[[float]]()
    a = cbs.add(lambda t: calls.append(("a", t)))
    cbs.add(lambda t: calls.append(("b", t)))
    cbs(1.0)
    a.remove()
    a.remove()  # twice: nothing more happens
    cbs(2.0)
    assert calls == [("a", 1.0), ("b", 1.0), ("b", 2.0)]
    assert len(cbs) == 1


def test_a_callback_may_remove_itself_mid_call_and_the_others_still_run() -> None:
    calls: list[str] = []
    cbs = Callbacks[[float]]()

    def once(t: float) -> None:
        calls.append("once")
        handle.remove()

    handle = cbs.add(once)
    cbs.add(lambda t: calls.append("always"))
    cbs(0.0)
    cbs(0.1)
    assert calls == ["once", "always", "always"]


def test_a_callback_that_raises_stops_the_call_there() -> None:
    calls: list[str] = []
    cbs = Callbacks[[float]]()

    def fail(t: float) -> None:
        raise KeyError("stop")

    cbs.add(lambda t: calls.append("before"))
    cbs.add(fail)
    cbs.add(lambda t: calls.append("after"))
    with pytest.raises(KeyError):
        cbs(0.0)
    assert calls == ["before"]


def test_the_same_function_added_twice_is_removed_once_per_handle() -> None:
    calls: list[float] = []
    cbs = Callbacks[[float]]()
    first = cbs.add(calls.append)
    cbs.add(calls.append)
    first.remove()
    cbs(3.0)
    assert calls == [3.0]
