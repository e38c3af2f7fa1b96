from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter
from sqlalchemy import text

from server.api.deps import AdminUser, StateDep
from server.schemas import Health, Metrics

router = APIRouter(tags=["health"])


@router.get("/health")
def health(state: StateDep) -> Health:
    with state.engine.connect() as conn:
        conn.execute(text("SELECT 1"))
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
