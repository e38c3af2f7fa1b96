"""The services' errors as HTTP answers, in the bodies FastAPI itself gives: 404 and 415 with the
message as `detail`, 409 with `{msg, status}`, 422 as a request validation error at the input's
`loc` (what a client shows next to that input)."""

from __future__ import annotations

import math
from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from server.errors import (
    BusyError,
    ConflictError,
    InvalidInputError,
    NotFoundError,
    UnsupportedMediaError,
)

MAX_ECHO = 200  # characters of an input echoed back: a 20 MB body is not repeated in full
_DEPTH = 20


def renderable(value: Any, depth: int = 0) -> Any:
    """`value` as strict JSON can carry it: NaN and infinities as their names, text cut to
    MAX_ECHO with lone surrogates escaped, nesting below _DEPTH elided (the 422 echoes what
    it was given, and it was given what JSON cannot say)."""
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, str):
        text = value[:MAX_ECHO] + ("..." if len(value) > MAX_ECHO else "")
        return text.encode("utf-8", "backslashreplace").decode("utf-8")
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 2**63:
        return f"an integer of {len(str(abs(value)))} digits"
    if isinstance(value, dict | list | tuple):
        if depth >= _DEPTH:
            return "..."
        if isinstance(value, dict):
            items = list(value.items())[:MAX_ECHO]
            return {str(renderable(k)): renderable(v, depth + 1) for k, v in items}
        return [renderable(v, depth + 1) for v in list(value)[:MAX_ECHO]]
    return value


async def _validation(_: Request, e: Exception) -> JSONResponse:
    assert isinstance(e, RequestValidationError)
    errors = [renderable(jsonable_encoder(err)) for err in e.errors()]
    return JSONResponse({"detail": errors}, status_code=422)


async def _not_found(_: Request, e: Exception) -> JSONResponse:
    return JSONResponse({"detail": str(e)}, status_code=404)


async def _conflict(_: Request, e: Exception) -> JSONResponse:
    assert isinstance(e, ConflictError)
    return JSONResponse({"detail": {"msg": str(e), "status": e.status}}, status_code=409)


async def _unsupported(_: Request, e: Exception) -> JSONResponse:
    return JSONResponse({"detail": str(e)}, status_code=415)


async def _busy(_: Request, e: Exception) -> JSONResponse:
    assert isinstance(e, BusyError)
    headers = {"Retry-After": str(e.retry_after_s)}
    return JSONResponse({"detail": str(e)}, status_code=503, headers=headers)


async def _invalid(request: Request, e: Exception) -> JSONResponse:
    assert isinstance(e, InvalidInputError)
    # FastAPI's own order of keys, as its validation errors have them
    error: dict[str, Any] = {"type": "value_error", "loc": e.loc, "msg": str(e)}
    if e.value is not None:
        error["input"] = e.value
    return await _validation(request, RequestValidationError([error]))


def add_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(NotFoundError, _not_found)
    app.add_exception_handler(ConflictError, _conflict)
    app.add_exception_handler(UnsupportedMediaError, _unsupported)
    app.add_exception_handler(InvalidInputError, _invalid)
    app.add_exception_handler(BusyError, _busy)
    app.add_exception_handler(RequestValidationError, _validation)
