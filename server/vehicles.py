"""The registered vehicles with their live state from the bridge."""

from __future__ import annotations

import time
from datetime import UTC, datetime, timedelta

from sqlalchemy.orm import Session

from server import crud
from server.bridge import Bridge
from server.models import VehicleRow
from server.schemas import VehiclePublic


def read_vehicles(s: Session, *, bridge: Bridge) -> list[VehiclePublic]:
    return [vehicle_public(s, v, bridge=bridge) for v in crud.list_vehicles(s)]


def vehicle_public(s: Session, v: VehicleRow, *, bridge: Bridge) -> VehiclePublic:
    tel = bridge.telemetry.get(v.id)
    hb = bridge.heartbeats.get(v.id)
    # mode changes come as reliable events, telemetry may stop before the last one
    modes = [e for e in bridge.events.get(v.id, ()) if e.kind == "mode"]
    mode = modes[-1].detail.rsplit("-> ", 1)[-1] if modes else None
    job = crud.active_job_of(s, vehicle_id=v.id)
    seen = bridge.last_seen.get(v.id)  # on the monotonic clock
    last_seen = (
        datetime.now(UTC) - timedelta(seconds=time.monotonic() - seen) if seen is not None else None
    )
    return VehiclePublic(
        id=v.id,
        name=v.name,
        connected=bridge.connected(v.id),
        mode=mode or (tel.mode if tel is not None else (hb.mode if hb is not None else None)),
        pose=(tel.x, tel.y, tel.theta) if tel is not None else None,
        battery=tel.battery if tel is not None else None,
        last_seen=last_seen,
        job_id=job.id if job is not None else None,
        job_name=job.name if job is not None else None,
    )
