"""Passwords (argon2) and access tokens (JWT, HS256 only: an algorithm allow-list of one)."""

from __future__ import annotations

import secrets
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime, timedelta
from typing import Any

import jwt
from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError

ALGORITHM = "HS256"
_hasher = PasswordHasher()


def hash_password(password: str) -> str:
    return _hasher.hash(password)


def verify_password(password: str, hashed: str) -> bool:
    try:
        return _hasher.verify(hashed, password)
    except (VerificationError, InvalidHashError):
        return False


_DUMMY_HASH = hash_password(secrets.token_urlsafe(16))


def check_password(password: str, hashed: str | None) -> bool:
    """Whether `password` matches `hashed`; with None (no such user) a hash all the same, so
    the answer takes as long whether or not the user exists."""
    ok = verify_password(password, hashed or _DUMMY_HASH)
    return ok and hashed is not None


def create_access_token(subject: str, *, key: str, minutes: int) -> str:
    now = datetime.now(UTC)
    claims = {"sub": subject, "iat": now, "exp": now + timedelta(minutes=minutes)}
    return jwt.encode(claims, key, algorithm=ALGORITHM)


def decode_access_token(token: str, *, key: str) -> dict[str, Any] | None:
    """The claims of a valid, unexpired token signed by `key` with HS256; None otherwise (a
    token naming "none" or another algorithm is refused by the allow-list)."""
    try:
        claims: dict[str, Any] = jwt.decode(
            token, key, algorithms=[ALGORITHM], options={"require": ["exp", "sub"]}
        )
    except jwt.PyJWTError:
        return None
    return claims


class LoginBusyError(Exception):
    """Too many password hashes at once: the login is refused now (503), not queued."""


class LoginLimiter:
    """At most `max_failures` failed logins per client address in `window_s`, remembering at
    most `max_clients` clients (the least recently failed forgotten first: memory stays
    bounded under a flood of addresses), and at most `max_hashes` password checks at once
    (each argon2 hash takes 64 MiB and tens of milliseconds)."""

    def __init__(
        self,
        max_failures: int,
        window_s: float,
        *,
        max_clients: int = 10_000,
        max_hashes: int = 2,
    ) -> None:
        self.max_failures = max_failures
        self.window_s = window_s
        self.max_clients = max_clients
        self._failures: OrderedDict[str, deque[float]] = OrderedDict()
        self._lock = threading.Lock()
        self._hashes = threading.BoundedSemaphore(max_hashes)
        self.refused_busy = 0

    def __len__(self) -> int:
        return len(self._failures)

    def _recent(self, key: str) -> deque[float]:
        q = self._failures.get(key)
        if q is None:
            return deque()
        cutoff = time.monotonic() - self.window_s
        while q and q[0] < cutoff:
            q.popleft()
        if not q:
            del self._failures[key]
        return q

    def retry_after(self, key: str) -> float | None:
        """Seconds until `key` may try again, or None if it may now."""
        with self._lock:
            q = self._recent(key)
            if len(q) < self.max_failures:
                return None
            return max(0.0, q[0] + self.window_s - time.monotonic())

    def failed(self, key: str) -> None:
        with self._lock:
            q = self._recent(key)
            q.append(time.monotonic())
            while len(q) > self.max_failures:  # more than that tells nothing more
                q.popleft()
            self._failures[key] = q
            self._failures.move_to_end(key)
            while len(self._failures) > self.max_clients:
                self._failures.popitem(last=False)

    def succeeded(self, key: str) -> None:
        with self._lock:
            self._failures.pop(key, None)

    @contextmanager
    def hashing(self) -> Iterator[None]:
        """A slot for one password check, or LoginBusyError at once if all are taken."""
        if not self._hashes.acquire(blocking=False):
            with self._lock:
                self.refused_busy += 1
            raise LoginBusyError
        try:
            yield
        finally:
            self._hashes.release()
