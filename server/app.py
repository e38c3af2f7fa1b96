"""The base station's FastAPI application: `create_app(settings)`.

On start it brings the database to the newest migration, opens Zenoh (embedding a router on
`zenoh_listen`, or as a client of `zenoh_connect`), mounts the protocol bridge on it and
starts the job supervisor; on stop it closes them in reverse.
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fastapi import APIRouter, FastAPI, Request
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from protocol.mission import Mission
from protocol.transport import ZenohEndpoints
from protocol.vehicle import VehicleParams
from server.api.deps import AppState
from server.api.routes import auth, events, fields, health, jobs, photos, vehicles
from server.bridge import Bridge, ping_key
from server.core.config import Settings
from server.core.db import make_engine, migrate, session_factory
from server.core.security import LoginLimiter
from server.jobs import JobSupervisor, mission_of, restore
from server.models import JobRow
from server.weeds import record_photos, unrecorded_photos
from server.zenoh_access import RouterHost
from server.zenoh_session import open_session

if TYPE_CHECKING:
    from server.viewer import BaseView

API = "/api/v1"
WEB = Path(__file__).resolve().parents[1] / "web"
log = logging.getLogger(__name__)


def zenoh_endpoints(settings: Settings) -> ZenohEndpoints:
    """The bridge's session: a client of an external router, or (without auth) the embedded
    router itself; with auth the bridge is a client of `RouterHost` instead."""
    if settings.zenoh_connect:
        return ZenohEndpoints(
            mode="client",
            connect=settings.zenoh_connect,
            user=settings.zenoh_user,
            password=settings.zenoh_password,
        )
    return ZenohEndpoints(mode="router", listen=settings.zenoh_listen)


def running_jobs(sessions: sessionmaker[Session]) -> bool:
    with sessions() as s:
        return (
            s.scalars(select(JobRow.id).where(JobRow.status.in_(("running", "paused")))).first()
            is not None
        )


def base_view(settings: Settings, sessions: sessionmaker[Session], bridge: Bridge) -> BaseView:
    """The 3D view on `settings.viser_port`, of the running jobs, fed by the bridge."""
    import viser

    from server.viewer import BaseView, ViewedJob

    missions: dict[str, Mission] = {}  # parsed once per job

    def running() -> list[ViewedJob]:
        with sessions() as s:
            rows = s.scalars(
                select(JobRow)
                .where(JobRow.status.in_(("running", "paused")), JobRow.vehicle_id.is_not(None))
                .order_by(JobRow.updated_at.desc())
            ).all()
            out = []
            for job in rows:
                if job.id not in missions:
                    missions[job.id] = mission_of(job)
                out.append(
                    ViewedJob(
                        job_id=job.id,
                        vehicle=str(job.vehicle_id),
                        mission=missions[job.id],
                        row_spacing=float(job.spec["row_spacing"]),
                        label=f"{job.id[:8]} on {job.vehicle_id}",
                    )
                )
            return out

    server = viser.ViserServer(host=settings.host, port=settings.viser_port or 0, verbose=False)
    view = BaseView(
        server, wheel_positions=[w.position for w in VehicleParams().wheels], jobs=running
    )
    bridge.listeners.append(view.feed)
    return view


def create_app(settings: Settings) -> FastAPI:
    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        engine = make_engine(settings.database_url)
        migrate(engine)
        sessions = session_factory(engine)
        router: RouterHost | None = None
        if not settings.zenoh_connect and settings.zenoh_auth:
            router = RouterHost(
                data_dir=settings.data_dir,
                farm=settings.farm,
                listen=settings.zenoh_listen,
                busy=lambda: running_jobs(sessions),
                ping=ping_key(settings.farm),
            )
            router.start()
            session = open_session(router.client_endpoints())
        else:
            session = open_session(zenoh_endpoints(settings))
        bridge = Bridge(session, settings.farm, settings.data_dir / "bridge")
        state = AppState(
            settings=settings,
            engine=engine,
            sessions=sessions,
            bridge=bridge,
            limiter=LoginLimiter(settings.login_failures_max, settings.login_window_s),
            jwt_key=settings.jwt_key(),
            router=router,
        )

        def record(meta: dict[str, Any]) -> None:
            record_photos(sessions, [meta])

        bridge.photos.on_stored = record
        recorded = record_photos(sessions, unrecorded_photos(sessions, bridge.photos))
        if recorded:
            log.info("recorded %d photo(s) stored before the last stop", recorded)
        restored = restore(sessions, bridge)
        if restored:
            log.info("restored %d running job(s): %s", len(restored), ", ".join(restored))
        supervisor = JobSupervisor(sessions, bridge)
        supervisor.start()
        view = base_view(settings, sessions, bridge) if settings.viser_port is not None else None
        state.view = view
        app.state.agbot = state
        try:
            yield
        finally:
            if view is not None:
                view.close()
                view.server.stop()
            supervisor.close()
            bridge.close()
            session.close()
            if router is not None:
                router.close()
            engine.dispose()

    app = FastAPI(
        title="agbot base station",
        version="1",
        lifespan=lifespan,
        openapi_url=f"{API}/openapi.json",
        docs_url="/docs",
    )
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["*"],
            allow_headers=["*"],
        )

    @app.middleware("http")
    async def upload_limit(request: Request, call_next: Any) -> Any:
        length = request.headers.get("content-length")
        if length is not None and length.isdigit() and int(length) > settings.max_upload_bytes:
            return JSONResponse(
                status_code=413,
                content={"detail": f"the body is over the {settings.max_upload_mb:g} MB limit"},
            )
        return await call_next(request)

    api = APIRouter(prefix=API)
    routers = (health, auth, fields, vehicles, jobs, events, photos)
    for r in (m.router for m in routers):
        api.include_router(r)
    app.include_router(api)
    # the farmer's UI (web/, its libraries vendored): after the API, which it must not shadow
    web = settings.web_dir or WEB
    if web.is_dir():
        app.mount("/", StaticFiles(directory=web, html=True), name="web")
    else:
        log.warning("no UI: %s is not a directory (set AGBOT_WEB_DIR)", web)
    return app
