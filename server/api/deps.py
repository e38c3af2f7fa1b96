"""The routes' dependencies, as `Annotated` types."""

from __future__ import annotations

import asyncio
import contextlib
import secrets
import time
from collections.abc import AsyncIterator, Coroutine
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Annotated, Any, TypeVar

from anyio import CancelScope, CapacityLimiter
from fastapi import Depends, HTTPException, Query, Request, status
from fastapi.responses import Response
from fastapi.security import OAuth2PasswordBearer
from pydantic import BaseModel
from sqlalchemy import Engine
from sqlalchemy.orm import Session, SessionTransaction, sessionmaker
from starlette.concurrency import run_in_threadpool

from server.api.watch import RowWatch
from server.bridge import Bridge
from server.changes import ReadCache
from server.core.config import Settings
from server.core.db import DatabasePing
from server.core.security import LoginLimiter, decode_access_token
from server.crud import get_user_by_id
from server.models import JobRow, User
from server.tiles import MBTiles
from server.workers import PlanPool
from server.zenoh_access import RouterHost

if TYPE_CHECKING:  # the view loads viser, which a server without one must not import
    from server.rehearsal import Rehearsals
    from server.viewer import BaseView


class UserCache:
    """Users by id for `ttl_s`: a burst of requests with one token looks its user up once; a
    user deleted or changed in the database is seen within `ttl_s`. Used from the event loop
    only (the auth dependencies), so it needs no lock."""

    def __init__(self, *, ttl_s: float = 1.0, max_users: int = 1000) -> None:
        self.ttl_s, self.max_users = ttl_s, max_users
        self._users: dict[str, tuple[float, User]] = {}

    def get(self, user_id: str) -> User | None:
        hit = self._users.get(user_id)
        if hit is None or time.monotonic() >= hit[0]:
            return None
        return hit[1]

    def put(self, user_id: str, user: User) -> None:
        if len(self._users) >= self.max_users:  # many tokens at once: start again
            self._users.clear()
        self._users[user_id] = (time.monotonic() + self.ttl_s, user)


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
    # /health's check of the database (made on start: its limiter belongs to the event loop)
    db_ping: DatabasePing | None = None
    users: UserCache = field(default_factory=UserCache)
    # the job rows the event streams follow, one poll a job (made with the first stream)
    job_rows: RowWatch[Any] | None = None
    # GET /jobs's rows, read again once a write is committed (server/changes.py)
    job_lists: ReadCache[list[JobRow]] = field(default_factory=ReadCache)
    # GET /jobs's threads (made on start): few, its work is mostly the GIL's; with the 40 of
    # the routes taking turns at it every answer waited longer, /health's with them
    list_threads: CapacityLimiter | None = None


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


async def get_state(request: Request) -> AppState:
    # async: a sync dependency is a trip to the thread pool for each request
    state: AppState = request.app.state.agbot
    return state


StateDep = Annotated[AppState, Depends(get_state)]
T = TypeVar("T")
GONE_POLL_S = 0.1


def plans(state: AppState) -> PlanPool:
    assert state.plans is not None, "the planning pool starts with the app"
    return state.plans


async def as_json(model: BaseModel, *, status_code: int = 200) -> Response:
    """`model` rendered on the thread pool: a large answer (a 50 ha plan's GeoJSON is
    megabytes) must not hold the event loop, as FastAPI's rendering of an async route's
    return value would."""
    body = await run_in_threadpool(model.model_dump_json)
    return Response(body, status_code=status_code, media_type="application/json")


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


async def get_session(state: StateDep) -> AsyncIterator[Session]:
    """A session in a transaction, committed when the endpoint returns (rolled back if it
    raises). Made on the event loop (it connects only at its first query) and ended in one
    trip to the thread pool, shielded: a cancelled request still gives its connection back.
    A sync generator would cost two trips, one to enter it and one to leave it."""
    s = state.sessions()
    tx = s.begin()
    try:
        yield s
    except BaseException:
        with CancelScope(shield=True):
            await run_in_threadpool(_end_session, s, tx, commit=False)
        raise
    with CancelScope(shield=True):
        await run_in_threadpool(_end_session, s, tx, commit=True)


def _end_session(s: Session, tx: SessionTransaction, *, commit: bool) -> None:
    try:
        if tx.is_active:  # a route may have closed its session early (the plan routes)
            if commit:
                tx.commit()
            else:
                tx.rollback()
    finally:
        s.close()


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


async def get_principal(state: StateDep, token: TokenDep) -> Principal:
    return await _principal(state, token)


async def get_principal_or_query(request: Request, state: StateDep, token: TokenDep) -> Principal:
    """As `get_principal`, or the token in the `access_token` query: for the routes a
    browser reads without headers (an EventSource, a map's tile images) only; elsewhere a
    token in a URL would end up in logs and histories."""
    return await _principal(state, token or request.query_params.get("access_token"))


async def _principal(state: AppState, token: str | None) -> Principal:
    # on the event loop: the admin token and a JWT are checked without a thread; the user
    # is looked up on the thread pool, or found in the cache of the last second
    if not token:
        raise _unauthorized("not authenticated: log in at /api/v1/auth/token")
    admin = state.settings.admin_token
    if admin and secrets.compare_digest(token.encode(), admin.encode()):
        return Principal("admin-token", "admin")
    claims = decode_access_token(token, key=state.jwt_key)
    if claims is None:
        raise _unauthorized("the token is invalid or has expired")
    user_id = str(claims["sub"])
    user = state.users.get(user_id)
    if user is None:
        user = await run_in_threadpool(_user, state.sessions, user_id)
        if user is None:
            raise _unauthorized("the token's user no longer exists")
        state.users.put(user_id, user)
    return Principal(user.username, user.role, user)


def _user(sessions: sessionmaker[Session], user_id: str) -> User | None:
    with sessions() as s:
        return get_user_by_id(s, user_id=user_id)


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
