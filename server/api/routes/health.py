from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter
from sqlalchemy import text

from server.api.deps import StateDep
from server.schemas import Health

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
        rehearser=state.rehearsals is not None,
    )
