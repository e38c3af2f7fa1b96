"""Limits on every request, before any route sees it (a pure ASGI middleware):

- the body: counted as it is read, whatever Content-Length says (a chunked upload has none),
  and refused with 413 once over `max_bytes`; the rest is never read, nor spooled to disk;
- the path and query: no NUL characters or bytes that are not UTF-8 (PostgreSQL cannot hold
  them, so an id `%00` would be a 500): 422 naming the path or the query.
"""

from __future__ import annotations

import json
from typing import Any
from urllib.parse import unquote_to_bytes

Scope = dict[str, Any]
Message = dict[str, Any]


class BodyTooLargeError(Exception):
    """Raised from `receive` once a body is over the limit (the middleware answers 413)."""


def _bad_text(raw: bytes) -> bool:
    """Whether percent-decoded `raw` holds a NUL or is not UTF-8."""
    decoded = unquote_to_bytes(raw)
    if b"\x00" in decoded:
        return True
    try:
        decoded.decode("utf-8")
    except UnicodeDecodeError:
        return True
    return False


async def _answer(send: Any, status: int, body: dict[str, Any]) -> None:
    data = json.dumps(body).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(data)).encode())]
    if status == 413:
        headers.append((b"connection", b"close"))
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": data})


def _invalid(where: str, msg: str) -> dict[str, Any]:
    return {"detail": [{"type": "value_error", "loc": [where], "msg": msg}]}


class RequestLimits:
    def __init__(self, app: Any, *, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    def _too_large(self) -> dict[str, Any]:
        mb = self.max_bytes / (1024 * 1024)
        return {"detail": f"the body is over the {mb:g} MB upload limit"}

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        raw_path = scope.get("raw_path") or scope["path"].encode("utf-8", "surrogateescape")
        if "\x00" in scope["path"] or _bad_text(raw_path):
            await _answer(send, 422, _invalid("path", "the path holds a NUL or non-UTF-8 byte"))
            return
        if _bad_text(scope.get("query_string", b"").replace(b"+", b" ")):
            await _answer(send, 422, _invalid("query", "the query holds a NUL or non-UTF-8 byte"))
            return
        headers = dict(scope.get("headers", []))
        length = headers.get(b"content-length", b"")
        if length.isdigit() and int(length) > self.max_bytes:
            await _answer(send, 413, self._too_large())
            return
        await self._counted(scope, receive, send)

    async def _counted(self, scope: Scope, receive: Any, send: Any) -> None:
        """The app with a `receive` that counts the body, and a `send` that answers 413 in
        place of whatever the app makes of a body cut short (FastAPI says 400)."""
        got = 0
        over = False
        started = False

        async def counted_receive() -> Message:
            nonlocal got, over
            if over:
                raise BodyTooLargeError
            msg: Message = await receive()
            if msg["type"] == "http.request":
                got += len(msg.get("body", b""))
                if got > self.max_bytes:
                    over = True
                    raise BodyTooLargeError
            return msg

        async def guarded_send(msg: Message) -> None:
            nonlocal started
            if over:
                if not started:
                    started = True
                    await _answer(send, 413, self._too_large())
                return
            if msg["type"] == "http.response.start":
                started = True
            await send(msg)

        try:
            await self.app(scope, counted_receive, guarded_send)
        except BodyTooLargeError:
            if not started:
                started = True
                await _answer(send, 413, self._too_large())
