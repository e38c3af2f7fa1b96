"""The base station's FastAPI application: `create_app(settings)`.

On start it brings the database to the newest migration, opens Zenoh (embedding a router on
`zenoh_listen`, or as a client of `zenoh_connect`), mounts the protocol bridge on it and
starts the job supervisor; on stop it closes them in reverse.
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator, Iterator
from contextlib import ExitStack, asynccontextmanager, contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from anyio import CapacityLimiter, to_thread
from fastapi import APIRouter, FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.staticfiles import StaticFiles
from sqlalchemy.orm import Session, sessionmaker

from protocol.mission import Mission
from protocol.transport import ZenohEndpoints
from protocol.vehicle import VehicleParams
from server import crud
from server.api.deps import AppState
from server.api.errors import add_error_handlers
from server.api.limits import RequestLimits
from server.api.routes import (
    auth,
    events,
    fields,
    health,
    jobs,
    photos,
    rehearsals,
    tiles,
    vehicles,
)
from server.bridge import Bridge, ping_key
from server.core.config import Settings
from server.core.db import DatabasePing, make_engine, migrate, pool_size_for, session_factory
from server.core.security import LoginLimiter
from server.files import create_private, private_dir
from server.jobs import restore
from server.photos import PhotoLimits
from server.rehearsal import Rehearsals, Rehearser
from server.stored import mission_of, row_spacing_of
from server.supervisor import JobSupervisor
from server.tiles import MBTiles
from server.weeds import record_photos, unrecorded_photos
from server.workers import PlanPool
from server.zenoh_access import RouterHost
from transport import ZenohLink

if TYPE_CHECKING:
    from server.viewer import BaseView

API = "/api/v1"
# GET /jobs's threads: under bench.load's 50 clients (SQLite, one run each, load average 3.7
# to 5.7) 4 gave /health p99 22 ms and GET /jobs p99 84 ms, 8 gave 119 and 183 ms, the
# routes' 40 threads 124 and 132 ms; 2 and 1 gave fewer answers a second
LIST_THREADS = 4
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


def _any_running(sessions: sessionmaker[Session]) -> bool:
    with sessions() as s:
        return crud.any_running_job(s)


@contextmanager
def open_bridge(
    settings: Settings, sessions: sessionmaker[Session]
) -> Iterator[tuple[Bridge, RouterHost | None]]:
    """The protocol bridge on its Zenoh link, and the embedded router that checks
    credentials where there is one (it takes new ones only while no job runs)."""
    router: RouterHost | None = None
    if not settings.zenoh_connect and settings.zenoh_auth:
        router = RouterHost(
            data_dir=settings.data_dir,
            farm=settings.farm,
            listen=settings.zenoh_listen,
            busy=lambda: _any_running(sessions),
            ping=ping_key(settings.farm),
        )
        router.start()
        link = ZenohLink(router.client_endpoints())
    else:
        link = ZenohLink(zenoh_endpoints(settings))
    bridge = Bridge(
        link, settings.farm, settings.data_dir / "bridge", photo_limits=photo_limits(settings)
    )
    try:
        yield bridge, router
    finally:
        bridge.close()
        link.close()
        if router is not None:
            router.close()


def photo_limits(settings: Settings) -> PhotoLimits:
    return PhotoLimits(
        partials=settings.photo_partials_max,
        partial_bytes=int(settings.photo_partial_mb * 1024 * 1024),
        partial_s=settings.photo_partial_s,
        max_pixels=settings.max_photo_pixels,
    )


def base_view(settings: Settings, sessions: sessionmaker[Session], bridge: Bridge) -> BaseView:
    """The 3D view on `settings.viser_port`, of the running jobs, fed by the bridge."""
    import viser

    from server.viewer import BaseView, ViewedJob

    missions: dict[str, Mission] = {}  # parsed once per job

    def running() -> list[ViewedJob]:
        with sessions() as s:
            jobs = [job for job in crud.running_jobs(s) if job.vehicle_id is not None]
            for job in jobs:
                if job.id not in missions:  # loaded (deferred) only the first time
                    missions[job.id] = mission_of(job)
        out = []
        for job in jobs:
            out.append(
                ViewedJob(
                    job_id=job.id,
                    vehicle=str(job.vehicle_id),
                    mission=missions[job.id],
                    row_spacing=row_spacing_of(job),
                    label=f"{job.id[:8]} on {job.vehicle_id}",
                )
            )
        return out

    def latest() -> ViewedJob | None:
        with sessions() as s:
            job = crud.latest_run_job(s)
            if job is None:
                return None
            photos = crud.photos_of_mission(s, mission_id=str(job.mission_id))
            return ViewedJob(
                job_id=job.id,
                vehicle=str(job.vehicle_id),
                mission=mission_of(job),
                row_spacing=row_spacing_of(job),
                label=f"{job.id[:8]} on {job.vehicle_id}",
                photographed=tuple(p.sample_id for p in photos if p.sample_id is not None),
            )

    server = viser.ViserServer(host=settings.host, port=settings.viser_port or 0, verbose=False)
    view = BaseView(
        server,
        wheel_positions=[w.position for w in VehicleParams().wheels],
        jobs=running,
        latest=latest,
        store=settings.data_dir / "view",
    )
    bridge.on_message(view.feed)  # for as long as the bridge lives
    return view


def _record_photos(sessions: sessionmaker[Session], bridge: Bridge) -> None:
    """Record each photo the bridge stores from now on, and those stored before the last stop
    that were not recorded."""

    def record(meta: dict[str, Any]) -> None:
        record_photos(sessions, [meta])

    bridge.photos.on_stored(record)
    recorded = record_photos(sessions, unrecorded_photos(sessions, bridge.photos))
    if recorded:
        log.info("recorded %d photo(s) stored before the last stop", recorded)


def create_app(settings: Settings, *, rehearser: Rehearser | None = None) -> FastAPI:
    """`rehearser`: what rehearses a job's mission in simulation (agbot gives worker
    processes running `agbot rehearse`); without one the rehearsal routes answer 503."""

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        private_dir(settings.data_dir)
        if settings.db_url is None:  # SQLite's own file, 0600 before SQLite creates it
            create_private(settings.data_dir / "agbot.db")
        # closed in reverse: the view, the supervisor, the bridge, the database
        with ExitStack() as opened:
            # every route thread may hold a connection at once: the pool is sized for them
            to_thread.current_default_thread_limiter().total_tokens = settings.threads
            engine = make_engine(settings.database_url, pool_size=pool_size_for(settings.threads))
            opened.callback(engine.dispose)
            migrate(engine)
            sessions = session_factory(engine)
            bridge, router = opened.enter_context(open_bridge(settings, sessions))
            state = AppState(
                settings=settings,
                engine=engine,
                sessions=sessions,
                bridge=bridge,
                limiter=LoginLimiter(
                    settings.login_failures_max,
                    settings.login_window_s,
                    max_clients=settings.login_clients_max,
                    max_hashes=settings.login_hashes_max,
                ),
                jwt_key=settings.jwt_key(),
                router=router,
            )
            state.db_ping = DatabasePing(engine)
            state.list_threads = CapacityLimiter(LIST_THREADS)
            state.plans = PlanPool(
                workers=settings.plan_workers,
                queue=settings.plan_queue,
                budget_s=settings.plan_budget_s,
            )
            opened.callback(state.plans.close)
            if rehearser is not None:
                state.rehearsals = Rehearsals(
                    rehearser,
                    settings.data_dir / "rehearsals",
                    running=settings.rehearsals_running,
                    queued=settings.rehearsals_queued,
                )
                opened.callback(state.rehearsals.close)
            if settings.tiles is not None:
                state.tiles = MBTiles(settings.tiles)
                opened.callback(state.tiles.close)
            _record_photos(sessions, bridge)
            restored = restore(sessions, bridge)
            if restored:
                log.info("restored %d running job(s): %s", len(restored), ", ".join(restored))
            supervisor = JobSupervisor(sessions, bridge)
            supervisor.start()
            opened.callback(supervisor.close)
            if settings.viser_port is not None:
                view = state.view = base_view(settings, sessions, bridge)
                opened.callback(view.server.stop)
                opened.callback(view.close)
            app.state.agbot = state
            yield

    app = FastAPI(
        title="agbot base station",
        version="1",
        lifespan=lifespan,
        openapi_url=f"{API}/openapi.json",
        docs_url="/docs",
    )
    # outermost but for CORS (added after: a 413 still carries its headers)
    app.add_middleware(RequestLimits, max_bytes=settings.max_upload_bytes)
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["*"],
            allow_headers=["*"],
        )

    add_error_handlers(app)
    api = APIRouter(prefix=API)
    routers = (health, auth, fields, vehicles, rehearsals, jobs, events, photos, tiles)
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
