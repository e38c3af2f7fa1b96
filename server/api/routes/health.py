from __future__ import annotations

import functools
from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter

from server.api.deps import AdminUser, StateDep
from server.schemas import Health, Metrics

router = APIRouter(tags=["health"])


@functools.cache
def _version() -> str:
    # once: reading the package's metadata is a scan of site-packages, a millisecond or more
    try:
        return version("agbot")
    except PackageNotFoundError:
        return "unknown"


@router.get("/health")
async def health(state: StateDep) -> Health:
    # async and no thread of the routes' pool: /health answers while they are all busy
    assert state.db_ping is not None, "the database ping starts with the app"
    await state.db_ping.check()
    return Health(
        status="ok",
        version=_version(),
        database=state.engine.dialect.name,
        zenoh="client" if state.settings.zenoh_connect else "router",
        viewer_port=state.settings.viser_port,
        rehearser=state.rehearsals is not None,
    )


@router.get("/metrics")
def metrics(state: StateDep, _: AdminUser) -> Metrics:
    """What the base station has refused and holds (admins only): the bridge's refused
    messages by reason, half-sent photos per vehicle, the login limiter's clients."""
    bridge = state.bridge
    return Metrics(
        bridge_rejections=dict(bridge.rejections),
        photos_half_sent=bridge.photos.partials(),
        photos_expired=bridge.photos.expired,
        login_clients=len(state.limiter),
        login_refused_busy=state.limiter.refused_busy,
    )
