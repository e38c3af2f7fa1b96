"""The base station's tables (SQLAlchemy 2). Geometry is kept as WGS84 GeoJSON (JSON), so
SQLite and PostgreSQL hold the same; the planner does the geometry."""

from __future__ import annotations

import uuid
from datetime import UTC, datetime
from typing import Any, ClassVar

from sqlalchemy import JSON, DateTime, Float, ForeignKey, Integer, String, Text
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column


def _now() -> datetime:
    return datetime.now(UTC)


def aware(dt: datetime) -> datetime:
    """`dt` with its zone: SQLite keeps none, and every time stored is UTC."""
    return dt if dt.tzinfo is not None else dt.replace(tzinfo=UTC)


def new_id() -> str:
    return uuid.uuid4().hex


class Base(DeclarativeBase):
    type_annotation_map: ClassVar[dict[Any, Any]] = {dict[str, Any]: JSON, list[Any]: JSON}


class User(Base):
    __tablename__ = "users"

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    username: Mapped[str] = mapped_column(String(64), unique=True, index=True)
    hashed_password: Mapped[str] = mapped_column(String(200))
    role: Mapped[str] = mapped_column(String(16), default="farmer")  # farmer | admin
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=_now)


class FieldRow(Base):
    __tablename__ = "fields"

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    name: Mapped[str] = mapped_column(String(200))
    boundary: Mapped[dict[str, Any]] = mapped_column()  # GeoJSON geometry, WGS84
    holes: Mapped[list[Any]] = mapped_column(default=list)  # GeoJSON geometries, WGS84
    guidance: Mapped[list[Any]] = mapped_column(default=list)  # AB lines {name, lon_a, ..}
    area_m2: Mapped[float] = mapped_column(Float)
    source: Mapped[str] = mapped_column(String(32), default="geojson")
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=_now)


class VehicleRow(Base):
    __tablename__ = "vehicles"

    id: Mapped[str] = mapped_column(String(63), primary_key=True)  # its Zenoh key id
    name: Mapped[str] = mapped_column(String(200))
    zenoh_user: Mapped[str] = mapped_column(String(100), unique=True)
    zenoh_password_hash: Mapped[str] = mapped_column(String(200))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=_now)


class JobRow(Base):
    __tablename__ = "jobs"

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    field_id: Mapped[str] = mapped_column(ForeignKey("fields.id", ondelete="RESTRICT"), index=True)
    vehicle_id: Mapped[str | None] = mapped_column(
        ForeignKey("vehicles.id", ondelete="SET NULL"), nullable=True
    )
    name: Mapped[str] = mapped_column(String(200), default="")
    status: Mapped[str] = mapped_column(String(16), default="draft", index=True)
    spec: Mapped[dict[str, Any]] = mapped_column()  # the JobCreate as given
    stats: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    mission_id: Mapped[str | None] = mapped_column(String(64), nullable=True, index=True)
    frame: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)  # its LocalFrame
    legs_total: Mapped[int] = mapped_column(Integer, default=0)
    waypoints_total: Mapped[int] = mapped_column(Integer, default=0)
    samples_total: Mapped[int] = mapped_column(Integer, default=0)
    distance_m: Mapped[float | None] = mapped_column(Float, nullable=True)
    start_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    legs_done: Mapped[int] = mapped_column(Integer, default=0)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=_now)
    updated_at: Mapped[datetime] = mapped_column(
        DateTime(timezone=True), default=_now, onupdate=_now
    )
    # the mission and its GeoJSON are megabytes on a large field: loaded only by what returns
    # or drives them; listings and event streams read the counts and ids above. Last (on
    # SQLite, migration 0005): a column after them would be read through their pages
    mission: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True, deferred=True)
    plan_geojson: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True, deferred=True)


class PhotoRow(Base):
    """A photo the vehicle sent: the bytes are on disk under their sha256 (PhotoStore), the
    rest is here; `analysis` is filled in once, by the job supervisor soon after it is recorded."""

    __tablename__ = "photos"

    sha256: Mapped[str] = mapped_column(String(64), primary_key=True)
    mission_id: Mapped[str | None] = mapped_column(String(64), index=True, nullable=True)
    vehicle_id: Mapped[str | None] = mapped_column(String(63), nullable=True)
    sample_id: Mapped[str | None] = mapped_column(String(100), nullable=True)
    seq: Mapped[int | None] = mapped_column(Integer, nullable=True)
    x: Mapped[float | None] = mapped_column(Float, nullable=True)
    y: Mapped[float | None] = mapped_column(Float, nullable=True)
    theta: Mapped[float | None] = mapped_column(Float, nullable=True)
    t: Mapped[float | None] = mapped_column(Float, nullable=True)
    size_bytes: Mapped[int] = mapped_column(Integer)
    content_type: Mapped[str] = mapped_column(String(32))
    source: Mapped[str] = mapped_column(String(16), default="vehicle")  # vehicle | upload
    analysis: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    received_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=_now)
