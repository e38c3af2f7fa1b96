"""Parties on a link, each closed after the test."""

from __future__ import annotations

from collections.abc import Callable, Iterator

from transport import Link


def parties(make: Callable[[], Link]) -> Iterator[Callable[[], Link]]:
    """A generator for a fixture: yields a function that opens another party with `make` on
    each call, and closes them all (newest first) when resumed."""
    opened: list[Link] = []

    def open_link() -> Link:
        opened.append(make())
        return opened[-1]

    yield open_link
    for link in reversed(opened):
        link.close()
