from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.security import OAuth2PasswordRequestForm

from protocol.checks import check_text
from server import crud
from server.api.deps import AdminUser, CurrentUser, SessionDep, StateDep
from server.core.security import LoginBusyError, check_password, create_access_token
from server.models import aware
from server.schemas import Token, UserCreate, UserPublic

router = APIRouter(tags=["auth"])


def _check_form(form: OAuth2PasswordRequestForm) -> None:
    """A username and password a database and argon2 take: 422 naming the one that is not."""
    for name, value, most in (("username", form.username, 64), ("password", form.password, 256)):
        try:
            check_text(value, f"the {name}")
            if len(value) > most:
                raise ValueError(f"the {name} is longer than {most} characters")
        except ValueError as e:
            raise RequestValidationError(
                [{"type": "value_error", "loc": ("body", name), "msg": str(e)}]
            ) from None


@router.post("/auth/token")
def login(
    request: Request,
    form: Annotated[OAuth2PasswordRequestForm, Depends()],
    state: StateDep,
) -> Token:
    """OAuth2 password flow: a bearer token for the username and password. Failed logins
    are limited per client address (the one the server sees: a proxy's X-Forwarded-For only
    where the settings trust it); password checks at once are limited too (503 when busy)."""
    _check_form(form)
    key = request.client.host if request.client else "?"
    wait = state.limiter.retry_after(key)
    if wait is not None:
        raise HTTPException(
            status_code=status.HTTP_429_TOO_MANY_REQUESTS,
            detail=f"too many failed logins: try again in {wait:.0f} s",
            headers={"Retry-After": str(int(wait) + 1)},
        )
    try:
        with state.limiter.hashing():
            # the user read, and the connection given back before the slow hash: logins
            # must not hold the pool's connections that every other request needs
            with state.sessions() as s:
                user = crud.get_user(s, username=form.username)
                user_id, hashed = (user.id, user.hashed_password) if user else (None, None)
            ok = check_password(form.password, hashed)
    except LoginBusyError:
        raise HTTPException(
            status_code=status.HTTP_503_SERVICE_UNAVAILABLE,
            detail="too many logins at once: try again in a second",
            headers={"Retry-After": "1"},
        ) from None
    if not ok or user_id is None:
        state.limiter.failed(key)
        raise HTTPException(
            status_code=status.HTTP_401_UNAUTHORIZED,
            detail="wrong username or password",
            headers={"WWW-Authenticate": "Bearer"},
        )
    state.limiter.succeeded(key)
    minutes = state.settings.access_token_minutes
    token = create_access_token(user_id, key=state.jwt_key, minutes=minutes)
    return Token(access_token=token, expires_in=minutes * 60)


@router.get("/users/me")
def me(who: CurrentUser) -> UserPublic:
    if who.user is None:
        raise HTTPException(status_code=404, detail="the bootstrap admin token is no user")
    u = who.user
    return UserPublic(id=u.id, username=u.username, role=u.role, created_at=aware(u.created_at))


@router.post("/users", status_code=201)
def create_user(body: UserCreate, s: SessionDep, _: AdminUser) -> UserPublic:
    if crud.get_user(s, username=body.username) is not None:
        raise HTTPException(status_code=409, detail=f"user {body.username!r} exists")
    u = crud.create_user(s, username=body.username, password=body.password, role=body.role)
    return UserPublic(id=u.id, username=u.username, role=u.role, created_at=aware(u.created_at))
