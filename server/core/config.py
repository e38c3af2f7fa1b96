"""The base station's settings: from the environment (prefix `AGBOT_`) or the command line.

Everything has an embedded default, so `agbot server` alone runs a whole base station: SQLite
in the data directory, a Zenoh router embedded on `zenoh_listen`.
"""

from __future__ import annotations

import secrets
from pathlib import Path
from typing import Annotated

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from protocol.keys import check_id
from server.files import private_dir, write_private

MIN_SECRET = 32  # characters of the admin token and the JWT key


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="AGBOT_", extra="forbid", frozen=True)

    data_dir: Path = Path("agbot-data")
    db_url: str | None = Field(
        default=None,
        description="SQLAlchemy URL; default SQLite (WAL) in the data directory. "
        "PostgreSQL: postgresql+psycopg://user@host:5432/db",
    )
    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=0, le=65535)
    farm: str = "farm"
    zenoh_listen: list[str] = Field(default_factory=lambda: ["tcp/127.0.0.1:7447"])
    zenoh_connect: list[str] = Field(
        default_factory=list, description="an external router (zenohd): then nothing is embedded"
    )
    zenoh_auth: bool = Field(
        default=True,
        description="the embedded router asks for credentials and keeps each vehicle to its "
        "own keys (server/zenoh_access.py)",
    )
    zenoh_user: str | None = Field(default=None, description="with zenoh_connect: our user")
    zenoh_password: str | None = Field(default=None, repr=False)
    viser_port: int | None = Field(default=None, ge=0, le=65535)
    web_dir: Path | None = Field(default=None, description="the UI's files; default web/")
    secret_key: str | None = Field(
        default=None,
        repr=False,
        description="signs the JWTs (at least 32 characters); default a random one kept in "
        "the data dir",
    )
    admin_token: str | None = Field(
        default=None, repr=False, description="a bootstrap admin bearer token (32+ characters)"
    )
    access_token_minutes: int = Field(default=8 * 60, ge=1, le=30 * 24 * 60)
    login_failures_max: int = Field(default=5, ge=1)
    login_window_s: float = Field(default=300.0, gt=0)
    login_hashes_max: int = Field(
        default=2, ge=1, le=64, description="password hashes at once (64 MiB each): more is a 503"
    )
    login_clients_max: int = Field(
        default=10_000, ge=1, description="clients the failed-login limiter remembers"
    )
    trust_proxy_headers: bool = Field(
        default=False,
        description="take the client's address from X-Forwarded-For (behind a reverse proxy "
        "on forwarded_allow_ips only); else the address the server sees",
    )
    forwarded_allow_ips: str = Field(
        default="127.0.0.1", description="with trust_proxy_headers: the proxies' addresses"
    )
    cors_origins: Annotated[list[str], NoDecode] = Field(default_factory=list)
    max_upload_mb: float = Field(default=20.0, gt=0, description="any request's body")
    threads: int = Field(
        default=40,
        ge=1,
        le=400,
        description="the routes' thread pool; the database's "
        "connection pool is sized to it (server/core/db.py)",
    )
    plan_workers: int = Field(
        default=2, ge=1, le=64, description="plans made at once, each in its own process"
    )
    plan_queue: int = Field(
        default=4, ge=0, le=1000, description="plans that may wait for a worker; more are a 503"
    )
    plan_budget_s: float = Field(
        default=30.0, gt=0, le=3600, description="a plan taking longer is stopped (a 422)"
    )
    max_unzipped_mb: float = Field(default=200.0, gt=0, description="a zip's members together")
    max_zip_members: int = Field(default=200, ge=1)
    max_orthophoto_mpx: float = Field(
        default=1000.0, gt=0, description="an orthophoto's pixels [millions] (read decimated)"
    )
    max_photo_mpx: float = Field(
        default=40.0, gt=0, description="a photo's pixels [millions], checked before decoding"
    )
    photo_partials_max: int = Field(
        default=8, ge=1, description="photos a vehicle may have half sent at once"
    )
    photo_partial_mb: float = Field(
        default=32.0, gt=0, description="the bytes of a vehicle's half-sent photos together"
    )
    photo_partial_s: float = Field(
        default=300.0, gt=0, description="a half-sent photo is dropped after this long"
    )
    telemetry_lost_s: float = Field(
        default=5.0, gt=0, le=600, description="a job's vehicle silent this long is an alert"
    )
    tiles: Path | None = Field(
        default=None,
        description="an MBTiles file of raster tiles the base serves as the UI's base map "
        "(offline; `agbot tiles` makes one from a GeoTIFF)",
    )
    tile_url: str | None = Field(
        default=None,
        description="an online base map's tile URL template, {z}/{x}/{y} (and {s}) in it; "
        "the browser fetches its tiles, the base station nothing",
    )
    rehearsals_running: int = Field(
        default=1, ge=1, le=16, description="mission rehearsals run at once (each a process)"
    )
    rehearsals_queued: int = Field(
        default=2, ge=0, le=100, description="rehearsals waiting; beyond, POST answers 503"
    )
    tile_attribution: str = Field(
        default="", max_length=500, description="what the online tiles' licence asks to show"
    )

    @field_validator("secret_key", "admin_token")
    @classmethod
    def _long_enough(cls, v: str | None) -> str | None:
        if v is not None and len(v) < MIN_SECRET:
            raise ValueError(
                f"at least {MIN_SECRET} characters (a guessable secret lets anyone in): "
                "e.g. python -c 'import secrets; print(secrets.token_urlsafe(32))'"
            )
        return v

    @field_validator("farm")
    @classmethod
    def _farm(cls, v: str) -> str:
        return check_id(v, "farm id")

    @field_validator("tile_url")
    @classmethod
    def _tile_url(cls, v: str | None) -> str | None:
        if v is None:
            return v
        missing = [k for k in ("{z}", "{x}", "{y}") if k not in v]
        if missing or not v.startswith(("http://", "https://")):
            raise ValueError(
                "a tile URL template is http(s)://... with {z}, {x} and {y} in it, "
                "e.g. https://tile.example.org/{z}/{x}/{y}.png"
                + (f" ({', '.join(missing)} missing)" if missing else "")
            )
        return v

    @field_validator("cors_origins", mode="before")
    @classmethod
    def _origins(cls, v: object) -> object:
        if isinstance(v, str):  # AGBOT_CORS_ORIGINS="http://a,http://b"
            return [o.strip() for o in v.split(",") if o.strip()]
        return v

    @property
    def database_url(self) -> str:
        return self.db_url or f"sqlite:///{(self.data_dir / 'agbot.db').resolve()}"

    @property
    def max_upload_bytes(self) -> int:
        return int(self.max_upload_mb * 1024 * 1024)

    @property
    def max_unzipped_bytes(self) -> int:
        return int(self.max_unzipped_mb * 1024 * 1024)

    @property
    def max_orthophoto_pixels(self) -> int:
        return int(self.max_orthophoto_mpx * 1e6)

    @property
    def max_photo_pixels(self) -> int:
        return int(self.max_photo_mpx * 1e6)

    def jwt_key(self) -> str:
        """The signing key: the configured one, or one made once and kept in the data dir
        (created 0600: it is never readable by others, not even for a moment)."""
        if self.secret_key:
            return self.secret_key
        path = self.data_dir / "secret_key"
        if not path.exists():
            private_dir(self.data_dir)
            write_private(path, secrets.token_urlsafe(48).encode(), exclusive=True)
        return path.read_text().strip()
