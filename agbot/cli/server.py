"""`agbot server`: the base station (REST API, Zenoh bridge, jobs) under uvicorn."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from pydantic import ValidationError

from agbot.cli._common import CliError

if TYPE_CHECKING:
    from agbot.cli._common import Subparsers
    from server.core.config import Settings


def add_parser(sub: Subparsers) -> None:
    sv = sub.add_parser("server", help="the base station: REST API, Zenoh bridge, jobs")
    sv.add_argument("--data-dir", help="database, photos and progress (AGBOT_DATA_DIR)")
    sv.add_argument("--host", help="listen address (default 127.0.0.1)")
    sv.add_argument("--port", type=int, help="HTTP port (default 8000)")
    sv.add_argument("--db", help="SQLAlchemy URL; default SQLite in the data directory")
    sv.add_argument("--farm", help="the farm id in the Zenoh keys")
    sv.add_argument("--zenoh-listen", help="embed a router listening here (tcp/0.0.0.0:7447)")
    sv.add_argument("--zenoh-connect", help="use an external router (zenohd) here instead")
    sv.add_argument(
        "--viser-port", type=int, help="the 3D view of the running jobs (AGBOT_VISER_PORT)"
    )
    sv.add_argument("--tiles", help="an MBTiles file (agbot tiles) as the UI's base map, offline")
    sv.add_argument("--tile-url", help="an online base map: a tile URL template, {z}/{x}/{y}")
    sv.add_argument("--tile-attribution", help="the online tiles' attribution")
    sv.set_defaults(func=run)


def server_settings(args: argparse.Namespace) -> Settings:
    """The base station's settings: the environment's (AGBOT_*), then these options."""
    from server.core.config import Settings

    given = {
        "data_dir": args.data_dir,
        "host": args.host,
        "port": args.port,
        "db_url": args.db,
        "farm": args.farm,
        "zenoh_listen": [args.zenoh_listen] if args.zenoh_listen else None,
        "zenoh_connect": [args.zenoh_connect] if args.zenoh_connect else None,
        "viser_port": args.viser_port,
        "tiles": args.tiles,
        "tile_url": args.tile_url,
        "tile_attribution": args.tile_attribution,
    }
    if args.zenoh_listen and args.zenoh_connect:
        raise CliError("--zenoh-listen and --zenoh-connect: embed a router or use one, not both")
    try:
        s = Settings(**{k: v for k, v in given.items() if v is not None})
        from protocol.transport import ZenohEndpoints

        ZenohEndpoints(listen=s.zenoh_listen, connect=s.zenoh_connect)
    except ValidationError as e:
        err = e.errors()[0]
        where = ".".join(str(x) for x in err["loc"])
        # an option given is named as one; the rest came from the environment
        env = where in Settings.model_fields and given.get(where) is None
        named = f"AGBOT_{where.upper()}" if env else f"--{where.replace('_', '-')}"
        raise CliError(f"{named}: {err['msg']}") from None
    if s.tiles is not None:
        from server.tiles import MBTiles, TilesError

        try:
            MBTiles(s.tiles).close()  # a bad file is said now, not as a failed start
        except TilesError as e:
            raise CliError(f"--tiles: {e}") from None
    return s


def run(args: argparse.Namespace) -> int:
    import uvicorn

    from agbot.rehearser import SubprocessRehearser
    from server.app import create_app

    s = server_settings(args)
    zenoh = s.zenoh_connect or s.zenoh_listen
    print(
        f"agbot server: http://{s.host}:{s.port}/ (API /api/v1, docs /docs); "
        f"database {s.database_url.split('://')[0]}; Zenoh "
        f"{'client of ' if s.zenoh_connect else 'router on '}{', '.join(zenoh)}"
        + (f"; 3D view http://{s.host}:{s.viser_port}/" if s.viser_port is not None else ""),
        flush=True,
    )
    uvicorn.run(
        create_app(s, rehearser=SubprocessRehearser()),
        host=s.host,
        port=s.port,
        log_level="warning",
        # SIGTERM: requests still running after 2 s are cancelled (a plan's worker killed
        # with them), so the server stops within seconds whatever it is doing
        timeout_graceful_shutdown=2,
        # X-Forwarded-For only from a proxy the settings trust: the login limiter keys on it
        proxy_headers=s.trust_proxy_headers,
        forwarded_allow_ips=s.forwarded_allow_ips,
    )
    return 0
