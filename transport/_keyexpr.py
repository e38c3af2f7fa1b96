"""Zenoh's key expressions, for the in-process link: chunks separated by `/`, where a
subscriber or queryable may use `*` for one chunk and `**` for any number of them."""

from __future__ import annotations

from functools import lru_cache
from itertools import pairwise

from transport._link import LinkError

_RESERVED = set("#?$")  # Zenoh's selector and partial-wildcard syntax, not supported here


def check(key_expr: str) -> str:
    """`key_expr` if Zenoh would take it (LinkError otherwise, in Zenoh's words)."""
    chunks = key_expr.split("/")
    if not key_expr or "" in chunks:
        raise LinkError(
            f"Invalid Key Expr `{key_expr}`: empty chunks are forbidden, "
            "as well as leading and trailing slashes"
        )
    for a, b in pairwise(chunks):
        if a == "**" and b in ("*", "**"):  # not Zenoh's canonical form (`*/**`, `**`)
            raise LinkError(f"Invalid Key Expr `{key_expr}`: `**/{b}` is not canonical")
    for c in chunks:
        if ("*" in c and c not in ("*", "**")) or _RESERVED & set(c):
            raise LinkError(f"Invalid Key Expr `{key_expr}`: unsupported chunk `{c}`")
    return key_expr


def intersects(a: str, b: str) -> bool:
    """Whether some concrete key matches both key expressions."""
    return _meet(tuple(a.split("/")), tuple(b.split("/")))


@lru_cache(maxsize=4096)
def _meet(a: tuple[str, ...], b: tuple[str, ...]) -> bool:
    if not a or not b:
        return all(c == "**" for c in a + b)
    x, y = a[0], b[0]
    if x == "**":  # matches nothing more, or eats b's first chunk and goes on
        return _meet(a[1:], b) or _meet(a, b[1:])
    if y == "**":
        return _meet(a, b[1:]) or _meet(a[1:], b)
    return (x == y or "*" in (x, y)) and _meet(a[1:], b[1:])
