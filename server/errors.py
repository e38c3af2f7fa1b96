"""What the services refuse, each error one kind of HTTP answer (`server.api.errors` maps them):
the services raise these and know nothing of HTTP, the routes need no try blocks."""

from __future__ import annotations

from typing import TypeVar

T = TypeVar("T")


class NotFoundError(Exception):
    """Nothing has that id (404: the message is the detail)."""


class ConflictError(Exception):
    """What the resource's state does not allow, e.g. a command the job's status does not take
    (409: the message and that status)."""

    def __init__(self, message: str, status: str) -> None:
        super().__init__(message)
        self.status = status


class InvalidInputError(Exception):
    """An input the schema took that names nothing usable (422 at `loc`, as a validation
    error); `value` is echoed as the error's `input` where given."""

    def __init__(
        self, loc: tuple[str | int, ...], message: str, *, value: object | None = None
    ) -> None:
        super().__init__(message)
        self.loc = loc
        self.value = value


class BusyError(Exception):
    """Too much is being done already: try again after `retry_after_s` (503, Retry-After)."""

    def __init__(self, message: str, *, retry_after_s: int) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s


class UnsupportedMediaError(Exception):
    """Bytes that are not what they must be, e.g. a photo that is no JPEG or PNG (415)."""


def found(value: T | None, message: str) -> T:
    """`value`, or NotFoundError(message) when there is none."""
    if value is None:
        raise NotFoundError(message)
    return value
