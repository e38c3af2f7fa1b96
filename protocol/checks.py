"""Checks every input from outside passes: text a database can hold, numbers a float can be.

JSON may carry what neither SQL nor IEEE floats take: NUL characters (PostgreSQL refuses them
in text and JSONB), lone surrogates (not UTF-8 at all), NaN and infinities (Python's json
reads them), integers of hundreds of digits (`float()` overflows) and nesting deep enough to
exhaust a recursive walk. These refuse them with a message saying where.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import AfterValidator

MAX_DEPTH = 10  # a GeoJSON Feature's coordinates lie 6 deep
MAX_ITEMS = 1_000_000  # values in one JSON document: a 20 MB body holds fewer
MAX_EXACT_INT = 2**53  # beyond it an integer is no longer a float exactly (nor a coordinate)


def check_text(v: str, what: str = "the text") -> str:
    """`v`, or ValueError if it holds a NUL character or a lone surrogate."""
    if "\x00" in v:
        raise ValueError(f"{what} holds a NUL character")
    try:
        v.encode("utf-8")
    except UnicodeEncodeError:
        raise ValueError(f"{what} holds a lone surrogate (not UTF-8 text)") from None
    return v


def _where(path: list[str | int]) -> str:
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path) or "the value"


def check_json(v: Any) -> Any:
    """`v` (parsed JSON), or ValueError naming the first place that holds bad text, a number
    that is not finite or too large an integer, or nesting beyond MAX_DEPTH."""
    stack: list[tuple[Any, list[str | int]]] = [(v, [])]
    seen = 0
    while stack:
        x, path = stack.pop()
        seen += 1
        if seen > MAX_ITEMS:
            raise ValueError(f"more than {MAX_ITEMS} values")
        if len(path) > MAX_DEPTH:
            raise ValueError(f"nested deeper than {MAX_DEPTH} at {_where(path)}")
        if isinstance(x, bool) or x is None:
            continue
        if isinstance(x, str):
            check_text(x, _where(path))
        elif isinstance(x, int):
            if abs(x) > MAX_EXACT_INT:
                raise ValueError(f"{_where(path)} is an integer too large for a number")
        elif isinstance(x, float):
            if not math.isfinite(x):
                raise ValueError(f"{_where(path)} is {x}: numbers must be finite")
        elif isinstance(x, dict):
            for k, item in x.items():
                check_text(str(k), f"a key at {_where(path)}")
                stack.append((item, [*path, str(k)]))
        elif isinstance(x, list | tuple):
            stack.extend((item, [*path, i]) for i, item in enumerate(x))
    return v


Text = Annotated[str, AfterValidator(check_text)]
"""A string without NUL characters or lone surrogates."""
JsonValue = Annotated[Any, AfterValidator(check_json)]
