from __future__ import annotations

import shlex

from fastapi import APIRouter, HTTPException, Request

from server import crud
from server.api.deps import AdminUser, AppState, CurrentUser, SessionDep, StateDep
from server.models import VehicleRow
from server.schemas import VehicleCreate, VehicleCreated, VehiclePublic
from server.vehicles import read_vehicles

router = APIRouter(prefix="/vehicles", tags=["vehicles"])


def agent_command(state: AppState, row: VehicleRow, password: str, host: str | None) -> str:
    """The shell command that runs the vehicle's agent against this base station: its router
    as the caller reaches this server (a router on every address has no one address)."""
    cfg = state.settings
    endpoint = (cfg.zenoh_connect or cfg.zenoh_listen or ["tcp/127.0.0.1:7447"])[0]
    proto, _, where = endpoint.partition("/")
    addr, _, port = where.rpartition(":")
    if addr in ("0.0.0.0", "[::]", "") and host:
        endpoint = f"{proto}/{host}:{port}"
    args = ["agbot", "agent", "--connect", endpoint, "--farm", cfg.farm, "--vehicle", row.id]
    args += ["--zenoh-user", row.zenoh_user, "--data-dir", f"vehicle-{row.id}"]
    return f"AGBOT_ZENOH_PASSWORD={shlex.quote(password)} {shlex.join(args)}"


def _created(state: AppState, row: VehicleRow, password: str, host: str | None) -> VehicleCreated:
    """The answer with the credentials, once the embedded router has them (`zenoh_active`:
    whether it takes them already)."""
    active = True  # no auth, or an external router: its own configuration decides
    if state.router is not None:
        active = bool(state.router.add_vehicle(row.zenoh_user, password))
    return VehicleCreated(
        id=row.id,
        name=row.name,
        zenoh_user=row.zenoh_user,
        zenoh_password=password,
        zenoh_active=active,
        agent_command=agent_command(state, row, password, host),
    )


@router.post("", status_code=201)
def create_vehicle(
    body: VehicleCreate, request: Request, s: SessionDep, state: StateDep, _: AdminUser
) -> VehicleCreated:
    """Register a vehicle; its Zenoh credentials are in this answer only. `zenoh_active`:
    whether the router takes them already (else once no job is running)."""
    if crud.get_vehicle(s, vehicle_id=body.id) is not None:
        raise HTTPException(status_code=409, detail=f"vehicle {body.id!r} exists")
    row, password = crud.create_vehicle(s, vehicle_id=body.id, name=body.name)
    return _created(state, row, password, request.url.hostname)


@router.post("/{vehicle_id}/credentials")
def new_credentials(
    vehicle_id: str, request: Request, s: SessionDep, state: StateDep, _: AdminUser
) -> VehicleCreated:
    """A new Zenoh password for the vehicle (the old one stops working when the router
    takes the new one); in this answer only."""
    row = crud.get_vehicle(s, vehicle_id=vehicle_id)
    if row is None:
        raise HTTPException(status_code=404, detail=f"no vehicle {vehicle_id}")
    password = crud.new_vehicle_password(s, row=row)
    return _created(state, row, password, request.url.hostname)


@router.get("")
def list_vehicles(s: SessionDep, state: StateDep, _: CurrentUser) -> list[VehiclePublic]:
    """Each vehicle with its live state from the bridge: connected (a heartbeat in the last
    3 s), last seen, mode, battery, and the job it is on."""
    return read_vehicles(s, bridge=state.bridge)
