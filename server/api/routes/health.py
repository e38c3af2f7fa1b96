from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from anyio import to_thread
from fastapi import APIRouter
from sqlalchemy import Engine, text

from server.api.deps import AdminUser, StateDep
from server.schemas import Health, Metrics

router = APIRouter(tags=["health"])


def _ping(engine: Engine) -> None:
    with engine.connect() as conn:
        conn.execute(text("SELECT 1"))


@router.get("/health")
async def health(state: StateDep) -> Health:
    # on threads of its own: a burst of requests holding the routes' threads must not make
    # the server look dead
    await to_thread.run_sync(_ping, state.engine, limiter=state.health_threads)
    try:
        v = version("agbot")
    except PackageNotFoundError:
        v = "unknown"
    return Health(
        status="ok",
        version=v,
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
