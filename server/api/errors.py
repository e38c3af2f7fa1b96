"""The services' errors as HTTP answers, in the bodies FastAPI itself gives: 404 and 415 with the
message as `detail`, 409 with `{msg, status}`, 422 as a request validation error at the input's
`loc` (what a client shows next to that input)."""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI, Request
from fastapi.exception_handlers import request_validation_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from server.errors import (
    BusyError,
    ConflictError,
    InvalidInputError,
    NotFoundError,
    UnsupportedMediaError,
)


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
    return await request_validation_exception_handler(request, RequestValidationError([error]))


def add_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(NotFoundError, _not_found)
    app.add_exception_handler(ConflictError, _conflict)
    app.add_exception_handler(UnsupportedMediaError, _unsupported)
    app.add_exception_handler(InvalidInputError, _invalid)
    app.add_exception_handler(BusyError, _busy)
