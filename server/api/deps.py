"""The routes' dependencies, as `Annotated` types."""

from __future__ import annotations

import asyncio
import contextlib
import secrets
from collections.abc import Coroutine, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Any, TypeVar

from fastapi import Depends, HTTPException, Query, Request, status
from fastapi.security import OAuth2PasswordBearer
from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker

from server.bridge import Bridge
from server.core.config import Settings
from server.core.security import LoginLimiter, decode_access_token
from server.crud import get_user_by_id
from server.models import User
from server.tiles import MBTiles
from server.workers import PlanPool
from server.zenoh_access import RouterHost

if TYPE_CHECKING:  # the view loads viser, which a server without one must not import
    from server.rehearsal import Rehearsals
    from server.viewer import BaseView


@dataclass
class AppState:
    settings: Settings
    engine: Engine
    sessions: sessionmaker[Session]
    bridge: Bridge
    limiter: LoginLimiter
    jwt_key: str  # read once at start (it may live in a file of the data dir)
    view: BaseView | None = None  # the 3D view, when it runs
    router: RouterHost | None = None  # the embedded router, when it checks credentials
    tiles: MBTiles | None = None  # the offline base map, when given one
    plans: PlanPool | None = None  # the planning workers (server/workers.py)
    rehearsals: Rehearsals | None = None  # when the composition root gave a rehearser


@dataclass(frozen=True)
class Principal:
    """Who is calling: a user, or the bootstrap admin token."""

    username: str
    role: str
    user: User | None = None

    @property
    def is_admin(self) -> bool:
        return self.role == "admin"


oauth2 = OAuth2PasswordBearer(tokenUrl="/api/v1/auth/token", auto_error=False)


def get_state(request: Request) -> AppState:
    state: AppState = request.app.state.agbot
    return state


StateDep = Annotated[AppState, Depends(get_state)]
T = TypeVar("T")
GONE_POLL_S = 0.1


def plans(state: AppState) -> PlanPool:
    assert state.plans is not None, "the planning pool starts with the app"
    return state.plans


async def until_gone(request: Request, work: Coroutine[Any, Any, T]) -> T:
    """`work`'s result, or its cancellation (its worker killed) when the client goes away."""
    task = asyncio.ensure_future(work)
    try:
        while True:
            done, _ = await asyncio.wait({task}, timeout=GONE_POLL_S)
            if done:
                return task.result()
            if await request.is_disconnected():
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task
                raise HTTPException(status_code=499, detail="the client went away")
    finally:
        if not task.done():  # the request itself cancelled (the server stopping)
            task.cancel()


def get_session(state: StateDep) -> Iterator[Session]:
    with state.sessions() as s, s.begin():
        yield s


# closed (committed) when the endpoint returns, not when the response is sent: a streamed
# response (SSE) must not hold a pooled connection for its whole life
SessionDep = Annotated[Session, Depends(get_session, scope="function")]
TokenDep = Annotated[str | None, Depends(oauth2)]


def _unauthorized(detail: str) -> HTTPException:
    return HTTPException(
        status_code=status.HTTP_401_UNAUTHORIZED,
        detail=detail,
        headers={"WWW-Authenticate": "Bearer"},
    )


def get_principal(state: StateDep, s: SessionDep, token: TokenDep) -> Principal:
    return _principal(state, s, token)


def get_principal_or_query(
    request: Request, state: StateDep, s: SessionDep, token: TokenDep
) -> Principal:
    """As `get_principal`, or the token in the `access_token` query: for the routes a
    browser reads without headers (an EventSource, a map's tile images) only; elsewhere a
    token in a URL would end up in logs and histories."""
    return _principal(state, s, token or request.query_params.get("access_token"))


def _principal(state: AppState, s: Session, token: str | None) -> Principal:
    if not token:
        raise _unauthorized("not authenticated: log in at /api/v1/auth/token")
    admin = state.settings.admin_token
    if admin and secrets.compare_digest(token.encode(), admin.encode()):
        return Principal("admin-token", "admin")
    claims = decode_access_token(token, key=state.jwt_key)
    if claims is None:
        raise _unauthorized("the token is invalid or has expired")
    user = get_user_by_id(s, user_id=str(claims["sub"]))
    if user is None:
        raise _unauthorized("the token's user no longer exists")
    return Principal(user.username, user.role, user)


CurrentUser = Annotated[Principal, Depends(get_principal)]
QueryTokenUser = Annotated[Principal, Depends(get_principal_or_query)]


def get_admin(who: CurrentUser) -> Principal:
    if not who.is_admin:
        raise HTTPException(status_code=status.HTTP_403_FORBIDDEN, detail="admins only")
    return who


AdminUser = Annotated[Principal, Depends(get_admin)]
# paging: bounded, so an absurd offset is a 422, not an integer the database cannot hold
Offset = Annotated[int, Query(ge=0, le=1_000_000_000)]
Limit = Annotated[int, Query(ge=1, le=1000)]
